"""ARCHITECTURE.md's topic table matches the schema classes, and the layers' rules hold."""

import ast
import re
from pathlib import Path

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
