"""The architecture checker (``tests/layers.py``) fails on each kind of violation, on a tree built for it."""

from pathlib import Path

import pytest

from tests.layers import MAX_LINES, check


def _tree(root: Path, files: dict[str, str]) -> Path:
    for rel, text in files.items():
        path = root / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
    for package in ("schemas", "runtime", "worlds", "services", "evaluation", "benchmarks", "cli"):
        (root / package).mkdir(exist_ok=True)
    return root


CLEAN = {
    "schemas/__init__.py": "",
    "schemas/base.py": "import math\nfrom pydantic import BaseModel\n",
    "runtime/bus.py": "import zenoh\nfrom schemas.base import BaseModel\n",
    "worlds/maps.py": "from schemas import base\n",
    "services/belief/core.py": "import numpy as np\nfrom schemas.base import BaseModel\nfrom . import graph\n"
                               "rng = np.random.default_rng(0)\n",
    "services/belief/graph.py": "import math\nfrom numpy import zeros\nfrom numpy.random import Generator\n",
    "services/belief/adapter.py": "import logging\nfrom runtime.bus import Bus\nfrom services.belief import core\n",
    "services/simulator/core.py": "from worlds.maps import World\n",
    "evaluation/harness.py": "import time\nfrom runtime.bus import Bus\nfrom worlds.maps import World\n",
    "benchmarks/belief.py": "from services.belief import core\nfrom evaluation import harness\n",
    "cli/main.py": "import benchmarks\nimport evaluation.harness\n",
}


def test_a_clean_tree_passes(tmp_path: Path) -> None:
    assert check(_tree(tmp_path, CLEAN)) == []


@pytest.mark.parametrize(("rel", "text", "expected"), [
    ("runtime/monitor.py", "from services.belief import adapter\n", "runtime may import only schemas"),
    ("schemas/keys.py", "from runtime import bus\n", "schemas may import only no project package"),
    ("evaluation/report.py", "from services.simulator.core import Simulator\n", "evaluation may import only"),
    ("services/planner/core.py", "from services.belief.graph import PlaceMap\n", "imports no other service"),
    ("services/belief/adapter.py", "from evaluation import harness\n", "services may import only"),
    ("services/belief/novelty.py", "from worlds.maps import World\n", "only the simulator reads worlds"),
    ("worlds/maps.py", "from services.simulator import core\n", "worlds may import only schemas"),
    ("evaluation/x.py", "import zenoh\n", "imports zenoh"),
    ("services/belief/core.py", "import time\n", "pure core imports time"),
    ("services/belief/core.py", "import logging\n", "pure core imports logging"),
    ("services/planner/efe.py", "from runtime.bus import Bus\n", "pure core imports runtime.bus"),
    ("services/belief/core.py", "def f():\n    return open('x')\n", "pure core calls open()"),
    ("services/perception/views.py", "def f():\n    print(1)\n", "pure core calls print()"),
    ("services/planner/mcts.py", "import numpy as np\nx = np.random.random()\n", "global generator"),
    ("services/belief/learning.py", "from ...runtime import bus\n", "pure core imports runtime"),
    ("services/belief/novelty.py", "from datetime import datetime\n", "pure core imports datetime"),
    ("services/planner/policies.py", "from pathlib import Path\n", "pure core imports pathlib"),
    ("services/belief/frontiers.py", "import shutil\n", "pure core imports shutil"),
    ("services/planner/mcts.py", "from concurrent.futures import ThreadPoolExecutor\n", "pure core imports concurrent"),
    ("services/planner/mcts.py", "from numpy.random import random\n", "global generator numpy.random.random"),
    ("services/planner/mcts.py", "from numpy import random\n", "global generator numpy.random"),
    ("services/planner/mcts.py", "import numpy as np\nrng = np.random.default_rng()\n", "unseeded default_rng"),
    ("services/belief/graph.py", "m = __import__('services.planner.graph')\n", "pure core calls __import__()"),
])
def test_each_violation_is_reported(tmp_path: Path, rel: str, text: str, expected: str) -> None:
    found = check(_tree(tmp_path, {**CLEAN, rel: text}))
    assert any(expected in line and rel in line for line in found), found


def test_a_long_file_needs_a_reason(tmp_path: Path) -> None:
    long = "x = 1\n" * (MAX_LINES + 1)
    found = check(_tree(tmp_path, {**CLEAN, "services/belief/core.py": long}))
    assert any("over 500" in line for line in found)
    in_tests = check(_tree(tmp_path / "with_tests", {**CLEAN, "tests/unit/test_big.py": long}))
    assert any("tests/unit/test_big.py" in line and "over 500" in line for line in in_tests)
    marked = "# long-file: one table of constants, generated\n" + long
    assert check(_tree(tmp_path, {**CLEAN, "services/belief/core.py": marked})) == []
