name: maze_31x31
description: 31x31 mazes with loops (10% of the remaining walls removed)
seed: 0
count: 300
map:
  generator: maze
  size: 31
  loops: 0.1
scenario:
  min_distance: 10
budget:
  time_s: 1.0
