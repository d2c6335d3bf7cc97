"""Without torch (``pip install .`` without the ``learn`` extra) the planners that need it fail
when they are built, with ModuleNotFoundError for 'torch' (the registry then lists them as
unavailable), never later inside ``plan()``; the ones that need no torch still build and plan."""

from __future__ import annotations

import subprocess
import sys

from conftest import cli_env

NO_TORCH = "import sys\nsys.modules['torch'] = None\n"


def _python(code: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-c", NO_TORCH + code],
        capture_output=True,
        text=True,
        env=cli_env(),
        timeout=120,
    )


def test_the_dqn_factories_cannot_be_loaded_without_torch() -> None:
    code = (
        "try:\n"
        "    from planners.dqn.planner import make_dqn\n"
        "except ModuleNotFoundError as exc:\n"
        "    print('missing', exc.name)\n"
        "else:\n"
        "    print('loaded')\n"
    )
    done = _python(code)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "missing torch"


def test_neural_astar_fails_when_built_and_its_vanilla_form_plans() -> None:
    code = (
        "import numpy as np\n"
        "from gridbench.api import Budget, Problem\n"
        "from planners.neural_astar.planner import make, make_vanilla\n"
        "try:\n"
        "    make()\n"
        "except ModuleNotFoundError as exc:\n"
        "    print('missing', exc.name)\n"
        "else:\n"
        "    print('built')\n"
        "grid = np.zeros((4, 4), dtype=bool)\n"
        "result = make_vanilla().planner.plan(\n"
        "    Problem(grid, (0, 0), (3, 3), 'moore'), Budget(), np.random.default_rng(0)\n"
        ")\n"
        "print(len(result.path) - 1)\n"
    )
    done = _python(code)
    assert done.returncode == 0, done.stderr
    assert done.stdout.splitlines() == ["missing torch", "3"]
