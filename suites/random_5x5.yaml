name: random_5x5
description: the paper's 5x5 setting (Lv et al. 2019); obstacle density U[0.1, 0.3] per map
seed: 0
count: 2000
map:
  generator: random
  size: 5
  density: [0.1, 0.3]
scenario:
  min_distance: 1
  max_distance: 15
budget:
  time_s: 1.0
  max_steps: 15
  train_episodes: 1000
