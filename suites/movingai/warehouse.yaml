name: mapf_warehouse
description: MAPF benchmark, warehouses; 100 .scen pairs per map
seed: 0
map:
  # MovingAI MAPF benchmark maps (movingai.com/benchmarks/mapf): point --maps-dir (or
  # GRIDBENCH_MAPS) at the folder with the .map files and at the one with the .scen files.
  source: movingai
  files:
    - warehouse-10-20-10-2-1.map
    - warehouse-10-20-10-2-2.map
    - warehouse-20-40-10-2-1.map
    - warehouse-20-40-10-2-2.map
  scen: "{stem}-even-1.scen"  # the first 'even' scenario file of each map
  per_map: 100                 # its first 100 lines
  water: blocked
budget:
  time_s: 1.0
