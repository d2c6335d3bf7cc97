"""Moved to ``gridbench.rl`` (the numpy parts to ``gridbench.rl.observations`` and
``gridbench.rl.mdp``, the gymnasium env to ``gridbench.rl.env``): a re-export of the numpy
names, kept until planners/dqn/train.py imports from there. It imports no gymnasium."""

from gridbench.rl.mdp import (  # noqa: F401 (re-exported)
    ACTION_NAMES,
    ACTIONS,
    Rewards,
    check_action,
    make_source,
    neighbour_table,
    transition_table,
)
from gridbench.rl.observations import (  # noqa: F401 (re-exported)
    DTYPES,
    IMAGE_SIZE,
    OBSERVATIONS,
    PLANE_ON,
    PLANES,
    check_dtype,
    check_flatten,
    check_image_fits,
    check_observation,
    encode_observation,
    grid_planes,
    grid_planes_batch,
    grid_to_image_planes,
    pixel_counts,
)
