name: mapf_random
description: MAPF benchmark, random maps (32x32 and 64x64, 10% and 20% blocked); 100 .scen pairs per map
seed: 0
map:
  # MovingAI MAPF benchmark maps (movingai.com/benchmarks/mapf): point --maps-dir (or
  # GRIDBENCH_MAPS) at the folder with the .map files and at the one with the .scen files.
  source: movingai
  files:
    - random-32-32-10.map
    - random-32-32-20.map
    - random-64-64-10.map
    - random-64-64-20.map
  scen: "{stem}-even-1.scen"  # the first 'even' scenario file of each map
  per_map: 100                 # its first 100 lines
  water: blocked
budget:
  time_s: 1.0
