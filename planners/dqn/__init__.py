"""DQN, P-DQN, N-DQN and PN-DQN (Lv et al., "Path Planning via an Improved DQN-based Learning
Policy", IEEE Access 2019), as one package.

Read in this order:

- ``config``: one dataclass per model, Table 2's values as defaults; P-DQN = DQN + the three
  policy switches (``depth``, ``breadth``, ``truncation="drop"``), N-DQN = DQN + the dense
  network, PN-DQN = both.
- ``networks``: the dense Q network of Table 1 (80x80 image and cell-resolution grid input),
  the plain Q networks, the value evaluation network E on the 3x3 neighbourhood.
- ``replay``: replay memory of cell-resolution states.
- ``policy``: epsilon schedule, argmax q*e, wandering detection, greedy-random policy, the
  parallel structure, and the batched greedy rollout (on ``gridbench.rl.mdp``).
- ``train``: the loop of Algorithms 1 and 2, on ``gridbench.rl.mdp.Episodes`` (the vector env's).
- ``trainer``: the four ``gridbench.trainers`` plugins (``gridbench train MODEL``).
- ``checkpoint``: file names from the training distribution, safe save and load.
- ``planner``: the registry's factories; a greedy rollout per query.

The study that reproduces the paper's Table 3 with them is ``research/lv2019/``.
"""
