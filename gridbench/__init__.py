"""gridbench: a pluggable benchmark suite that compares path planners on grid maps."""

__version__ = "0.1.0"
