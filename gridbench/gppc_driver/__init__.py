"""The C++ driver (``main.cpp``) that ``gridbench.gppc`` compiles into a GPPC entry in place of
the competition harness's ``main.cpp``; package data, read with ``importlib.resources``."""
