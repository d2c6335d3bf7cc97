name: mapf_game
description: MAPF benchmark, game maps (Dragon Age, Baldur's Gate, Warcraft III); 100 .scen pairs per map
seed: 0
map:
  # MovingAI MAPF benchmark maps (movingai.com/benchmarks/mapf): point --maps-dir (or
  # GRIDBENCH_MAPS) at the folder with the .map files and at the one with the .scen files.
  source: movingai
  files:
    - brc202d.map
    - den312d.map
    - den520d.map
    - ht_chantry.map
    - ht_mansion_n.map
    - lak303d.map
    - lt_gallowstemplar_n.map
    - orz900d.map
    - ost003d.map
    - w_woundedcoast.map
  scen: "{stem}-even-1.scen"  # the first 'even' scenario file of each map
  per_map: 100                 # its first 100 lines
  water: blocked
budget:
  time_s: 1.0
