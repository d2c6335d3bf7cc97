"""Neural A*'s encoder: the paper's CNN from the problem to a guidance cost map (torch).

Input "m+": two planes, the map (1 = free, 0 = blocked) and the start+goal map (1 on both cells).
Five 3x3 convolutions, 2 -> 32 -> 64 -> 128 -> 256 -> 1 channels with padding 1, each followed by
batch norm and all but the last by ReLU; a sigmoid gives ``phi`` in (0, 1) per cell. The layer
indices of the ``nn.Sequential`` (convolutions at 0, 3, 6, 9, 12, batch norms at 1, 4, 7, 10,
13) are those of the original implementation, so its published weights load by name (see
``planners.neural_astar.checkpoint``). Fully convolutional: any map size.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

#: Channels of the paper's CNN, input to output.
CHANNELS = (2, 32, 64, 128, 256, 1)


class CNNEncoder(nn.Module):
    """The paper's CNN encoder; ``forward(x)`` -> ``phi`` (N, 1, H, W) from ``x`` (N, 2, H, W)."""

    def __init__(self) -> None:
        super().__init__()
        layers: list[nn.Module] = []
        for i, (a, b) in enumerate(zip(CHANNELS, CHANNELS[1:], strict=False)):
            layers += [nn.Conv2d(a, b, 3, 1, 1), nn.BatchNorm2d(b)]
            if i < len(CHANNELS) - 2:
                layers.append(nn.ReLU())
        self.model = nn.Sequential(*layers)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.sigmoid(self.model(x))


def inputs(free: np.ndarray, start: tuple[int, int], goal: tuple[int, int]) -> torch.Tensor:
    """The encoder's input (1, 2, H, W) float32 for one problem (``free``: True = free)."""
    x = np.zeros((1, 2, *free.shape), dtype=np.float32)
    x[0, 0] = free
    x[0, 1][start] = 1.0
    x[0, 1][goal] = 1.0
    return torch.from_numpy(x)


def batch_inputs(free: torch.Tensor, starts: torch.Tensor, goals: torch.Tensor) -> torch.Tensor:
    """The encoder's input (N, 2, H, W) for a batch: ``free`` (N, H, W) float, ``starts`` and
    ``goals`` (N,) flat indices."""
    n, height, width = free.shape
    marks = torch.zeros(n, height * width, dtype=free.dtype, device=free.device)
    rows = torch.arange(n, device=free.device)
    marks[rows, starts] = 1.0
    marks[rows, goals] = 1.0
    return torch.stack([free, marks.reshape(n, height, width)], dim=1)
