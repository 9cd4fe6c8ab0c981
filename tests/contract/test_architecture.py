"""ARCHITECTURE.md's topic table matches the schema classes, and the layers' rules hold."""

import ast
import re
from collections.abc import Callable
from pathlib import Path
from typing import Any

from schemas import REGISTRY
from tests.layers import check

REPO = Path(__file__).resolve().parents[2]


def table_rows():
    text = (REPO / "ARCHITECTURE.md").read_text()
    block = text.split("<!-- topic-table", 1)[1].split("<!-- /topic-table -->", 1)[0]
    rows = {}
    for line in block.splitlines():
        m = re.match(r"\|\s*`([^`]+)`\s*\|\s*`([^`]+)`\s*\|", line)
        if m:
            rows[m.group(2)] = m.group(1)
    return rows


def test_topic_table_matches_registry():
    rows = table_rows()
    expected = {cls.SCHEMA: f"{cls.SERVICE}/{cls.TOPIC}/v{cls.VERSION}" for cls in REGISTRY.values()}
    assert rows == expected


def _imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text())
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module:
            names.add(node.module.split(".")[0])
    return names


def test_the_tree_follows_the_architecture():
    """Import direction, pure cores and file sizes (``tests/layers.py``; its own test breaks each rule)."""
    assert check(REPO) == []


NUMERIC_SCHEMAS = {"sweep.py": {"numpy", "cv2"}}
"""The one module of ``schemas`` that computes on arrays: what a ``LaserScan`` saw, the polygon fill both
grids built from scans share (a service may not import another service, and only the simulator imports
``worlds``)."""


def test_schemas_import_only_pydantic_msgpack_and_stdlib():
    allowed = {"pydantic", "msgpack", "schemas", "__future__", "typing", "enum", "math", "array", "re", "struct",
               "collections", "dataclasses"}
    for path in (REPO / "schemas").rglob("*.py"):
        assert _imports(path) <= allowed | NUMERIC_SCHEMAS.get(path.name, set()), path
    assert all((REPO / "schemas" / name).exists() for name in NUMERIC_SCHEMAS)


FILES_MODULE = Path("runtime/files.py")
"""The one implementation of durable atomic writes (``write_atomic``) and of a folder's fsync (``fsync_dir``)."""



PACKAGES = ("schemas", "runtime", "worlds", "services", "evaluation", "benchmarks", "cli")


def offences(check: Callable[[str], list[Any]], *, exempt: Path) -> dict[str, list[Any]]:
    """``{file: what check found}`` for every module of the packages but ``exempt`` where ``check`` finds something."""
    found = {}
    for package in PACKAGES:
        for path in sorted((REPO / package).rglob("*.py")):
            rel = path.relative_to(REPO)
            if rel != exempt and (hits := check(path.read_text())):
                found[str(rel)] = hits
    return found

def file_replacements(source: str) -> list[int]:
    """Lines of ``source`` that rename a file over another (``os.replace``, ``os.rename``) or open a folder to
    fsync it (``os.O_DIRECTORY``): what only ``runtime/files.py`` may do."""
    lines = []
    for node in ast.walk(ast.parse(source)):
        if (isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and node.value.id == "os"
                and node.attr in ("replace", "rename", "O_DIRECTORY")):
            lines.append(node.lineno)
    return sorted(set(lines))


def test_files_are_replaced_only_through_runtime_files():
    found = offences(file_replacements, exempt=FILES_MODULE)
    assert found == {}, "write through runtime.files.write_atomic / fsync_dir instead"


def test_the_replacement_check_sees_a_hand_made_atomic_write():
    by_hand = ("import os\ndef save(tmp, path, data):\n    tmp.write_bytes(data)\n    os.replace(tmp, path)\n"
               "def sync(d):\n    fd = os.open(d, os.O_RDONLY | os.O_DIRECTORY)\n    os.fsync(fd)\n")
    assert file_replacements(by_hand) == [4, 6]
    assert file_replacements("from runtime.files import write_atomic\nwrite_atomic('x', b'')\n") == []
    assert file_replacements((REPO / FILES_MODULE).read_text()) != []  # it does look at the real thing


GEOMETRY_MODULE = Path("schemas/geometry.py")
"""The one scalar angle wrap (``wrap_angle``, to ``(-pi, pi]``) and sector geometry."""


def _math_call(node: ast.AST, name: str) -> bool:
    return (isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) and node.func.attr == name
            and isinstance(node.func.value, ast.Name) and node.func.value.id == "math")


def angle_wraps(source: str) -> list[int]:
    """Lines of ``source`` that wrap an angle by hand: ``math.remainder(a, 2 pi)`` or
    ``math.atan2(math.sin(a), math.cos(a))`` (``schemas.geometry.wrap_angle`` is the one way)."""
    lines = []
    for node in ast.walk(ast.parse(source)):
        if _math_call(node, "remainder"):
            lines.append(node.lineno)
        elif (_math_call(node, "atan2") and isinstance(node, ast.Call) and len(node.args) == 2
              and _math_call(node.args[0], "sin") and _math_call(node.args[1], "cos")):
            lines.append(node.lineno)
    return lines


def test_angles_are_wrapped_only_by_schemas_geometry():
    found = offences(angle_wraps, exempt=GEOMETRY_MODULE)
    assert found == {}, "use schemas.geometry.wrap_angle"


def test_the_wrap_check_sees_both_conventions():
    by_hand = ("import math\nyaw = math.remainder(a + b, 2 * math.pi)\n"
               "turn = math.atan2(math.sin(a - b),\n                  math.cos(a - b))\nh = math.atan2(y, x)\n")
    assert angle_wraps(by_hand) == [2, 3]
    assert angle_wraps((REPO / GEOMETRY_MODULE).read_text()) != []


UNLISTED = {"__init__", "__main__", "config", "errors"}
"""Modules every service has, which the process table does not name."""


def test_the_process_table_names_every_module_of_every_service():
    """ARCHITECTURE.md's "Processes" table lists each service's modules by stage: none is left out."""
    text = (REPO / "ARCHITECTURE.md").read_text()
    missing = {}
    for service in sorted(p.name for p in (REPO / "services").iterdir() if (p / "__init__.py").exists()):
        row = next(line for line in text.splitlines() if line.startswith(f"| {service} | `services/{service}/`"))
        named = set(re.findall(r"`([\w/]+)`", row))
        modules = {p.stem for p in (REPO / "services" / service).glob("*.py")} - UNLISTED
        packages = {f"{p.name}/" for p in (REPO / "services" / service).iterdir() if (p / "__init__.py").exists()}
        if left := sorted((modules | packages) - named):
            missing[service] = left
    assert missing == {}


BODY_MODULE = Path("schemas/robot.py")
BODY_NAMES = {"radius_m", "step_m", "sector_count", "robot_radius_m", "ROBOT_RADIUS_M", "STEP_M", "SECTOR_COUNT"}
"""Names of the robot's dimensions: anywhere but ``RobotBody`` they take its value, never a number of their own."""


def restated_body(source: str) -> list[tuple[int, str]]:
    """Lines of ``source`` where a robot dimension gets a number: a default, a field or a constant."""
    found = []
    for node in ast.walk(ast.parse(source)):
        pairs: list[tuple[str, ast.expr]] = []
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            a = node.args
            defaulted = (a.posonlyargs + a.args)[len(a.posonlyargs) + len(a.args) - len(a.defaults):]
            pairs += [(p.arg, d) for p, d in zip(defaulted, a.defaults, strict=True)]
            pairs += [(p.arg, d) for p, d in zip(a.kwonlyargs, a.kw_defaults, strict=True) if d is not None]
        elif isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name) and node.value is not None:
            pairs.append((node.target.id, node.value))
        elif isinstance(node, ast.Assign):
            pairs += [(t.id, node.value) for t in node.targets if isinstance(t, ast.Name)]
        found += [(node.lineno, name) for name, value in pairs if name in BODY_NAMES
                  and isinstance(value, ast.Constant) and type(value.value) in (int, float)]
    return sorted(found)


def test_the_robot_body_is_stated_once():
    found = offences(restated_body, exempt=BODY_MODULE)
    assert found == {}, "take the value from schemas.robot.RobotBody"


def test_the_body_check_sees_defaults_fields_and_constants():
    source = ("ROBOT_RADIUS_M = 0.22\nclass S:\n    radius_m: float = 0.22\n"
              "def f(n, *, step_m: float = 0.65, sector_count=12, influence_radius_m=0.5):\n    pass\n"
              "def g(radius_m=RobotBody().radius_m):\n    pass\n")
    assert restated_body(source) == [(1, "ROBOT_RADIUS_M"), (3, "radius_m"), (4, "sector_count"), (4, "step_m")]
