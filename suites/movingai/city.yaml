name: mapf_city
description: MAPF benchmark, city streets (Berlin, Boston, Paris; 256x256); 100 .scen pairs per map
seed: 0
map:
  # MovingAI MAPF benchmark maps (movingai.com/benchmarks/mapf): point --maps-dir (or
  # GRIDBENCH_MAPS) at the folder with the .map files and at the one with the .scen files.
  source: movingai
  files:
    - Berlin_1_256.map
    - Boston_0_256.map
    - Paris_1_256.map
  scen: "{stem}-even-1.scen"  # the first 'even' scenario file of each map
  per_map: 100                 # its first 100 lines
  water: blocked
budget:
  time_s: 1.0
