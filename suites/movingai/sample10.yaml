name: mapf_sample10
description: ten MAPF benchmark maps, one of each kind, every line of their even-10 .scen files
seed: 0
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
