name: mapf_sample10_octile
description: the ten sample10 maps in MovingAI's own terms (8-connected, diagonals sqrt 2, no corner cutting); every .scen line, its optimal_length as the optimum
seed: 0
# MovingAI's movement model: each line's published optimal_length is the ground truth, checked
# against gridbench's octile search (1e-4); a line that disagrees is skipped and reported.
# Every other MovingAI suite runs the same way with `gridbench run SUITE --moves octile`.
moves: octile
map:
  # The ten maps and scenario files the tests use (../shared/data/movingai in this project);
  # any copy of the MAPF benchmark set has them too. Point --maps-dir at it.
  source: movingai
  files:
    - empty-8-8.map
    - empty-16-16.map
    - random-32-32-10.map
    - random-32-32-20.map
    - random-64-64-20.map
    - maze-32-32-2.map
    - room-32-32-4.map
    - warehouse-10-20-10-2-1.map
    - Berlin_1_256.map
    - den312d.map
  scen: "{stem}-even-10.scen"
  water: blocked
budget:
  time_s: 1.0
