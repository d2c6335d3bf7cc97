name: mapf_maze
description: MAPF benchmark, mazes (32x32 and 128x128, corridor widths 1-10); 100 .scen pairs per map
seed: 0
map:
  # MovingAI MAPF benchmark maps (movingai.com/benchmarks/mapf): point --maps-dir (or
  # GRIDBENCH_MAPS) at the folder with the .map files and at the one with the .scen files.
  source: movingai
  files:
    - maze-32-32-2.map
    - maze-32-32-4.map
    - maze-128-128-1.map
    - maze-128-128-2.map
    - maze-128-128-10.map
  scen: "{stem}-even-1.scen"  # the first 'even' scenario file of each map
  per_map: 100                 # its first 100 lines
  water: blocked
budget:
  time_s: 1.0
