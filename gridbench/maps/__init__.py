"""Grids only: map generators (``generators``), MovingAI ``.map``/``.scen`` files (``movingai``),
occupancy images and ROS maps (``image``), and a suite's map files, found and read (``files``).

No scenario is drawn here: ``gridbench.scenarios`` draws them on these maps.
"""
