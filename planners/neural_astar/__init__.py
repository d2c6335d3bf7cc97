"""Neural A* (Yonetani et al., ICML 2021): the planner ``neural-astar`` (``planner``), its
compiled search (``search``), the batched differentiable search (``differentiable``), the
paper's CNN encoder (``encoder``), checkpoints (``checkpoint``) and training (``train``,
``trainer``: ``gridbench train neural-astar``)."""
