"""The architecture's rules as a checker: import direction, pure cores, file length.

``check(root)`` returns every violation in the tree under ``root`` as one line each; the contract
test asserts there is none, and ``tests/unit/test_layers.py`` shows each rule failing on a
deliberately broken tree. The rules (``ARCHITECTURE.md``, "Layers"):

- **Direction.** A package imports only the project packages below it::

      cli -> benchmarks -> evaluation -> services -> runtime, worlds -> schemas

  ``evaluation`` imports no service's code (it drives the services as processes), a service
  imports no other service, and only the simulator imports ``worlds``. Only ``runtime`` imports
  zenoh.
- **Pure cores.** Every module of ``services/<name>/`` except its edges (``adapter``,
  ``__main__``, ``checkpoint``, ``storage``) is pure: it imports neither zenoh, the runtime,
  ``logging``, a clock (``time``, ``datetime``), the file system (``os``, ``pathlib``, ``shutil``,
  ``tempfile``, ``glob``), the network, processes or threads (``socket``, ``subprocess``,
  ``signal``, ``threading``, ``multiprocessing``, ``concurrent``, ``asyncio``), ``importlib``
  nor ``random``; it calls no ``open``, ``print``, ``input`` or ``__import__``; it uses no global
  random generator (``np.random.<f>`` or ``from numpy.random import <f>`` other than
  ``default_rng``/``Generator``/``PCG64``/``SeedSequence``) and seeds every ``default_rng``.
- **Size.** No Python file (the tests' too) is over ``MAX_LINES`` lines, unless it carries a
  ``# long-file: <reason>`` comment in its first 30 lines.
"""

from __future__ import annotations

import ast
from dataclasses import dataclass
from pathlib import Path

LAYERS: dict[str, frozenset[str]] = {
    "schemas": frozenset(),
    "runtime": frozenset({"schemas"}),
    "worlds": frozenset({"schemas"}),
    "services": frozenset({"schemas", "runtime", "worlds"}),
    "evaluation": frozenset({"schemas", "runtime", "worlds"}),
    "benchmarks": frozenset({"schemas", "runtime", "worlds", "services", "evaluation"}),
    "cli": frozenset({"schemas", "runtime", "worlds", "services", "evaluation", "benchmarks"}),
}
"""Each top-level package and the project packages it may import."""

EDGE_MODULES = frozenset({"adapter", "__main__", "checkpoint", "storage"})
"""Modules of a service that talk to the bus, files or the process: everything else is a pure core."""

IMPURE_MODULES = frozenset({"zenoh", "runtime", "logging", "time", "datetime", "os", "pathlib", "shutil", "tempfile",
                            "glob", "socket", "subprocess", "signal", "threading", "multiprocessing", "concurrent",
                            "asyncio", "importlib", "random"})
IMPURE_CALLS = frozenset({"open", "print", "input", "__import__"})
SEEDED_RNG = frozenset({"default_rng", "Generator", "PCG64", "SeedSequence"})
MAX_LINES = 500
LONG_FILE_MARK = "# long-file:"


@dataclass(frozen=True)
class Module:
    """One Python file of the tree: its path relative to the root and its dotted name."""

    path: Path
    name: str

    @property
    def package(self) -> str:
        """Its top-level package."""
        return self.name.split(".")[0]


def modules(root: Path) -> list[Module]:
    """Every Python file of the layered packages under ``root``."""
    out = []
    for package in LAYERS:
        for path in sorted((root / package).rglob("*.py")):
            rel = path.relative_to(root)
            parts = list(rel.with_suffix("").parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            out.append(Module(rel, ".".join(parts)))
    return out


def imported(tree: ast.AST, module: Module) -> set[str]:
    """Dotted names of every module ``tree`` imports (relative imports resolved against ``module``)."""
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = module.name.split(".")
                is_package = module.path.name == "__init__.py"
                base = base[: len(base) - node.level + (1 if is_package else 0)]
                if node.module:
                    names.add(".".join([*base, node.module]))
                else:
                    names |= {".".join([*base, a.name]) for a in node.names}
            elif node.module:
                names.add(node.module)
    return names


def direction_violations(module: Module, names: set[str]) -> list[str]:
    """Imports of ``module`` against the grain."""
    out = []
    allowed = LAYERS[module.package]
    parts = module.name.split(".")
    for name in sorted(names):
        top = name.split(".")[0]
        if top == "zenoh" and module.package != "runtime":
            out.append(f"{module.path}: imports zenoh (only runtime may)")
        if top not in LAYERS or top == module.package and top != "services":
            continue
        if top != module.package and top not in allowed:
            out.append(f"{module.path}: imports {name} ({module.package} may import only "
                       f"{', '.join(sorted(allowed)) or 'no project package'})")
        if module.package == "services" and top == "services" and len(parts) > 1:
            other = name.split(".")[1] if "." in name else ""
            if other and other != parts[1]:
                out.append(f"{module.path}: imports {name} (a service imports no other service)")
        if module.package == "services" and top == "worlds" and parts[1:2] != ["simulator"]:
            out.append(f"{module.path}: imports {name} (only the simulator reads worlds)")
    return out


def is_core(module: Module) -> bool:
    """Whether ``module`` is a pure core module of a service."""
    parts = module.name.split(".")
    return module.package == "services" and len(parts) >= 3 and parts[-1] not in EDGE_MODULES


def purity_violations(module: Module, tree: ast.AST, names: set[str]) -> list[str]:
    """Clock, files, network, logging or global randomness in a core module."""
    out = []
    for name in sorted(names):
        if name.split(".")[0] in IMPURE_MODULES:
            out.append(f"{module.path}: pure core imports {name}")
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and not node.level and node.module in ("numpy", "numpy.random"):
            for alias in node.names:
                if alias.name not in SEEDED_RNG and (node.module == "numpy.random" or alias.name == "random"):
                    out.append(f"{module.path}:{node.lineno}: pure core imports the global generator "
                               f"{node.module}.{alias.name}")
        if (isinstance(node, ast.Call) and not node.args and not node.keywords
                and (isinstance(node.func, ast.Attribute) and node.func.attr == "default_rng"
                     or isinstance(node.func, ast.Name) and node.func.id == "default_rng")):
            out.append(f"{module.path}:{node.lineno}: pure core draws from an unseeded default_rng()")
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id in IMPURE_CALLS:
            out.append(f"{module.path}:{node.lineno}: pure core calls {node.func.id}()")
        if (isinstance(node, ast.Attribute) and isinstance(node.value, ast.Attribute)
                and isinstance(node.value.value, ast.Name) and node.value.value.id in ("np", "numpy")
                and node.value.attr == "random" and node.attr not in SEEDED_RNG):
            out.append(f"{module.path}:{node.lineno}: pure core uses the global generator np.random.{node.attr}")
    return out


def size_violations(module: Module, text: str) -> list[str]:
    """A file over ``MAX_LINES`` lines with no written reason."""
    lines = text.splitlines()
    if len(lines) <= MAX_LINES or any(LONG_FILE_MARK in line for line in lines[:30]):
        return []
    return [f"{module.path}: {len(lines)} lines (over {MAX_LINES}: split it, or say why in a "
            f"'{LONG_FILE_MARK} <reason>' comment)"]


def check(root: Path) -> list[str]:
    """Every violation of the rules under ``root``, one line each (empty: the tree is clean)."""
    out: list[str] = []
    for module in modules(root):
        text = (root / module.path).read_text()
        tree = ast.parse(text, filename=str(module.path))
        names = imported(tree, module)
        out += direction_violations(module, names)
        if is_core(module):
            out += purity_violations(module, tree, names)
        out += size_violations(module, text)
    for path in sorted((root / "tests").rglob("*.py")):
        rel = path.relative_to(root)
        out += size_violations(Module(rel, ".".join(rel.with_suffix("").parts)), path.read_text())
    return out
