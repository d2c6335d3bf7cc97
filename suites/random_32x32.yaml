name: random_32x32
description: 32x32 random obstacles, density 20%
seed: 0
count: 500
map:
  generator: random
  size: 32
  density: 0.2
scenario:
  min_distance: 10
budget:
  time_s: 1.0
  max_steps: 256
