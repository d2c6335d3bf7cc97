"""The RL layer: the paper's grid navigation MDP and what learners see of it.

- ``mdp``: the MDP's rules, one step of N episodes at once (numpy), ``Episodes``, the actions,
  ``transition_table`` for tabular learners, ``make_source`` (where episodes come from);
- ``observations``: the observation planes (``grid`` and the paper's 80 x 80 ``image``),
  numpy only;
- ``env`` and ``vector_env``: ``GridNavEnv`` and ``GridNavVectorEnv``, the gymnasium
  environments (``gridbench/GridNav-v0``), the only modules of gridbench that import gymnasium.

A planner may import ``mdp`` and ``observations``; nothing here is imported by this package
itself, so ``import gridbench.rl.mdp`` needs neither gymnasium nor OpenCV.
"""
