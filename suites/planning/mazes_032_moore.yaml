name: mazes_032_moore
description: Neural A* 32x32 mazes, validation split; 8-connected unit-cost moves with corner cutting (moore); 5 starts per map
seed: 0
count: 500          # 100 validation maps, 5 scenarios each (scenario i on map i mod 100)
moves: moore        # the dataset's movement model; its distances are checked against the oracle
map:
  # The planning datasets of the Neural A* repository (github.com/omron-sinicx/neural-astar,
  # data/; MIT licence), in the GPPN layout. This reads a copy with the train and valid splits
  # only (../shared/data/planning-datasets in this project); point --maps-dir (or
  # GRIDBENCH_MAPS) at the folder that holds it. With the repository's full
  # mazes_032_moore_c8.npz, name that file here (and split: test for its test split).
  source: planning-dataset
  file: mazes_032_moore_c8.trainval.npz
  split: valid
budget:
  time_s: 1.0
