"""Grids only: map generators (``generators``), MovingAI ``.map``/``.scen`` files (``movingai``),
occupancy images and ROS maps (``image``), planning datasets (``planning_dataset``), a suite's
map files, found (``files``), and its ``map:`` section as one class per kind of source
(``sources``), which reads its maps and says how its scenarios are drawn.

No scenario is drawn here: ``gridbench.scenarios`` draws them on these maps.
"""
