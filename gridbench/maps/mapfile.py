"""One map read from a file (``MapFile``): shared by every map source that reads files."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np


@dataclass(frozen=True, eq=False)
class MapFile:
    """One resolved map: where it is, its grid, and its .scen files (MovingAI with scen)."""

    name: str
    path: Path
    grid: np.ndarray
    scen: tuple[Path, ...] = ()
    files: tuple[Path, ...] = ()
