name: random_128x128
description: 128x128 random obstacles, density 20%
seed: 0
count: 200
map:
  generator: random
  size: 128
  density: 0.2
scenario:
  min_distance: 50
budget:
  time_s: 2.0
