"""The README's "Adding a planner" example is a working planner: it plans valid paths under
every movement model through ``gridbench.moves.neighbours``, shortest in steps."""

from __future__ import annotations

import re
import sys
import types
from pathlib import Path

import numpy as np
import pytest

from gridbench.api import Budget, Problem
from gridbench.metrics import validate_path
from gridbench.oracle import distances

README = Path(__file__).resolve().parents[1] / "README.md"


def _example() -> types.ModuleType:
    blocks = re.findall(r"```python\n(.*?)```", README.read_text(), flags=re.S)
    (source,) = [b for b in blocks if "class MyPlanner" in b]
    module = types.ModuleType("readme_example")
    sys.modules[module.__name__] = module  # dataclasses look their module up
    try:
        exec(compile(source, str(README), "exec"), module.__dict__)
    finally:
        del sys.modules[module.__name__]
    return module


@pytest.mark.parametrize("moves", ["4", "octile", "moore"])
def test_the_readme_planner_plans_valid_shortest_step_paths(moves):
    planner = _example().make()
    rng = np.random.default_rng(3)
    planned = 0
    for _ in range(40):
        grid = rng.random((9, 11)) < 0.3
        free = np.argwhere(~grid)
        s, g = (tuple(int(v) for v in free[i]) for i in rng.choice(len(free), 2, replace=False))
        result = planner.plan(Problem(grid, s, g, moves), Budget(), rng)
        steps = distances(grid, g, "moore" if moves != "4" else "4")[s]
        if moves == "octile":
            reachable = np.isfinite(distances(grid, g, "octile")[s])
        else:
            reachable = np.isfinite(steps)
        if not reachable:
            assert result.path is None and result.failure
            continue
        cells, why = validate_path(grid, s, g, result.path, 10_000, moves=moves)
        assert cells is not None, why
        if moves != "octile":  # BFS: fewest steps, which is the optimum under 4 and moore
            assert len(cells) - 1 == steps
        planned += 1
    assert planned > 20
    assert "my-planner" in str(pytest.raises(Exception, _example().make, radius=1).value)
