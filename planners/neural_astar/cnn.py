"""The entry point of ``neural-astar``: Neural A* with its CNN encoder, which needs torch (the
``learn`` extra). torch is imported when this module is, so that without it the registry lists
the planner unavailable (``pip install 'gridbench[learn]'``) instead of failing its queries;
``neural-astar-vanilla`` (``planners.neural_astar.planner:make_vanilla``) needs no torch and
stays available."""

from __future__ import annotations

import torch  # noqa: F401  (the CNN encoder's; see the module docstring)

from gridbench.api import Declared, SuiteInfo, suite_aware
from planners.neural_astar import planner


@suite_aware
def make(suite: SuiteInfo | None, **config: object) -> Declared:
    """Neural A* (Yonetani et al. 2021): a CNN's guidance cost map, then A*; moves: moore."""
    return planner.make(suite, **config)
