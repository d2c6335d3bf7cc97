name: random_8x8
description: the paper's 8x8 setting (Lv et al. 2019); obstacle density U[0.1, 0.3] per map
seed: 0
count: 2000
map:
  generator: random
  size: 8
  density: [0.1, 0.3]
scenario:
  min_distance: 1
  # Every scenario must be solvable within the paper's step limit.
  max_distance: 25
budget:
  time_s: 1.0
  max_steps: 25
  train_episodes: 2000
