"""Moved to ``gridbench.rl.mdp``; re-exported until planners/dqn/train.py imports from there."""

from gridbench.rl.mdp import (  # noqa: F401 (re-exported)
    Episodes,
    GridMDP,
    Rewards,
    Transition,
    blocked_cells,
    neighbour_table,
    side_tables,
    transition_table,
)
