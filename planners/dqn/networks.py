"""The networks: Q networks (plain and dense, for ``grid`` and ``image`` observations) and the
value evaluation network E (PAPER.md, "Networks"; the paper's Table 1 and Fig. 5).

Every convolution is conv + batch norm + ReLU (``conv_bn``), as the paper says of all of its
convolutions. Inputs are the four planes [background, obstacle, agent, goal]:
(B, 4, 80, 80) for ``image``, (B, 4, N, N) for ``grid``.

- ``DenseQNetwork``: Table 1. Stem (8x8/4 conv on 80x80; choice: 3x3/1 on N x N grids), a 2x2
  average pool of stride 1 that keeps the size (padded on one side), three dense blocks of three
  layers (1x1 conv then 3x3 conv, each layer adds 16, 32, 32 channels: the paper's growth rate
  8, 16, 16 times bottleneck 2), transitions 1 and 2 (1x1 conv halving the channels, then a 3x3
  stride-2 conv halving the resolution), transition 3 (1x1 conv), FC 256, 4 outputs.
  80x80x4 -> 20x20x32 -> 20x20x80 -> 10x10x40 -> 10x10x136 -> 5x5x68 -> 5x5x164 -> 5x5x82.
  On an 8x8 grid: 8x8 -> 4x4 -> 2x2; on 5x5: 5x5 -> 3x3 -> 2x2 (choice).
- ``PlainQNetwork``: "conventional" (choice): Nature-DQN convolutions 8x8/4 32, 4x4/2 64,
  3x3/1 64, FC 512 on 80x80; three 3x3/1 convolutions 32, 64, 64 and FC 512 on grids.
- ``ENetwork``: E sees only the 3x3 cells around the agent (``neighbourhood_planes``: free,
  blocked-or-off-the-grid, goal) and outputs e(s, a) for the 4 actions. Choice: two 3x3
  convolutions (16, 32 channels), FC 64, 4 outputs; it sees cells, not pixels, for both kinds.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from gridbench.rl.observations import IMAGE_SIZE, grid_planes_batch, grid_to_image_planes

#: Channels each dense-block layer adds, per block (growth rate x bottleneck 2).
DENSE_GROWTH = (16, 32, 32)
DENSE_LAYERS = 3


def conv_bn(c_in: int, c_out: int, kernel: int, stride: int = 1, padding: int = 0) -> nn.Sequential:
    """Convolution + batch norm + ReLU."""
    return nn.Sequential(
        nn.Conv2d(c_in, c_out, kernel, stride, padding, bias=False),
        nn.BatchNorm2d(c_out),
        nn.ReLU(inplace=True),
    )


class DenseLayer(nn.Module):
    """1x1 conv then 3x3 conv; its output is concatenated to its input."""

    def __init__(self, c_in: int, growth: int) -> None:
        super().__init__()
        self.body = nn.Sequential(conv_bn(c_in, growth, 1), conv_bn(growth, growth, 3, 1, 1))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.cat([x, self.body(x)], dim=1)


def dense_block(c_in: int, growth: int, layers: int = DENSE_LAYERS) -> tuple[nn.Sequential, int]:
    block = nn.Sequential(*(DenseLayer(c_in + i * growth, growth) for i in range(layers)))
    return block, c_in + layers * growth


def transition(c_in: int, downsample: bool) -> tuple[nn.Sequential, int]:
    """1x1 conv halving the channels, then (transitions 1, 2) a 3x3 stride-2 conv."""
    c_out = c_in // 2
    parts = [conv_bn(c_in, c_out, 1)]
    if downsample:
        parts.append(conv_bn(c_out, c_out, 3, 2, 1))
    return nn.Sequential(*parts), c_out


def _conv_out(size: int, kernel: int, stride: int, padding: int) -> int:
    return (size + 2 * padding - kernel) // stride + 1


class DenseQNetwork(nn.Module):
    """The dense Q network of N-DQN and PN-DQN (Table 1); ``observation`` grid or image."""

    def __init__(self, observation: str, height: int, width: int, actions: int = 4) -> None:
        super().__init__()
        if observation == "image":
            self.stem = conv_bn(4, 32, 8, 4, 2)  # 80 -> 20
            h, w = _conv_out(IMAGE_SIZE, 8, 4, 2), _conv_out(IMAGE_SIZE, 8, 4, 2)
        else:
            self.stem = conv_bn(4, 32, 3, 1, 1)
            h, w = height, width
        # 2x2 average pool, stride 1, padded on the right and bottom: keeps the size.
        self.pool = nn.Sequential(nn.ZeroPad2d((0, 1, 0, 1)), nn.AvgPool2d(2, 1))
        channels = 32
        stages: list[nn.Module] = []
        for i, growth in enumerate(DENSE_GROWTH):
            block, channels = dense_block(channels, growth)
            trans, channels = transition(channels, downsample=i < 2)
            stages += [block, trans]
            if i < 2:
                h, w = _conv_out(h, 3, 2, 1), _conv_out(w, 3, 2, 1)
        self.features = nn.Sequential(*stages)
        self.feature_shape = (channels, h, w)
        self.head = nn.Sequential(
            nn.Flatten(),
            nn.Linear(channels * h * w, 256),
            nn.ReLU(inplace=True),
            nn.Linear(256, actions),
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.head(self.features(self.pool(self.stem(x))))

    def shapes(self, x: torch.Tensor) -> list[tuple[str, tuple[int, ...]]]:
        """Output shape (C, H, W) after each row of Table 1, for the shape test."""
        out = [("input", tuple(x.shape[1:]))]
        x = self.stem(x)
        out.append(("conv1", tuple(x.shape[1:])))
        x = self.pool(x)
        out.append(("pooling", tuple(x.shape[1:])))
        names = ["dense1", "transition1", "dense2", "transition2", "dense3", "transition3"]
        for name, stage in zip(names, self.features, strict=True):
            x = stage(x)
            out.append((name, tuple(x.shape[1:])))
        x = self.head[2](self.head[1](self.head[0](x)))
        out.append(("fc", tuple(x.shape[1:])))
        out.append(("output", tuple(self.head[3](x).shape[1:])))
        return out


class PlainQNetwork(nn.Module):
    """The plain ("conventional") Q network of DQN and P-DQN (choice, see module docstring)."""

    def __init__(self, observation: str, height: int, width: int, actions: int = 4) -> None:
        super().__init__()
        if observation == "image":
            self.features = nn.Sequential(
                conv_bn(4, 32, 8, 4), conv_bn(32, 64, 4, 2), conv_bn(64, 64, 3, 1)
            )
            side = _conv_out(_conv_out(_conv_out(IMAGE_SIZE, 8, 4, 0), 4, 2, 0), 3, 1, 0)
            flat = 64 * side * side
        else:
            self.features = nn.Sequential(
                conv_bn(4, 32, 3, 1, 1), conv_bn(32, 64, 3, 1, 1), conv_bn(64, 64, 3, 1, 1)
            )
            flat = 64 * height * width
        self.head = nn.Sequential(
            nn.Flatten(), nn.Linear(flat, 512), nn.ReLU(inplace=True), nn.Linear(512, actions)
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.head(self.features(x))


class ENetwork(nn.Module):
    """The value evaluation network E (Fig. 5): e(s, a) from the 3x3 neighbourhood."""

    def __init__(self, actions: int = 4) -> None:
        super().__init__()
        self.features = nn.Sequential(conv_bn(3, 16, 3, 1, 1), conv_bn(16, 32, 3, 1, 1))
        self.head = nn.Sequential(
            nn.Flatten(), nn.Linear(32 * 9, 64), nn.ReLU(inplace=True), nn.Linear(64, actions)
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.head(self.features(x))


def q_network(network: str, observation: str, height: int, width: int) -> nn.Module:
    """The Q network of a model: ``network`` is ``plain`` or ``dense``."""
    cls = DenseQNetwork if network == "dense" else PlainQNetwork
    # channels_last: oneDNN's convolutions are ~30% faster on these small maps in that layout.
    return cls(observation, height, width).to(memory_format=torch.channels_last)


# -- inputs, built from cell-resolution states (vectorised numpy) ------------------------------


def q_input(
    grids: np.ndarray, agents: np.ndarray, goals: np.ndarray, observation: str
) -> torch.Tensor:
    """Q network input of B states: grids (B, H, W) bool, agents and goals flat cells (B,)."""
    planes = grid_planes_batch(grids, agents, goals)
    if observation == "image":
        planes = grid_to_image_planes(planes)
    return torch.from_numpy(np.ascontiguousarray(planes)).contiguous(
        memory_format=torch.channels_last
    )


#: Offsets (d_row, d_col) of the 3x3 neighbourhood, row-major.
_WINDOW = np.array([(dr, dc) for dr in (-1, 0, 1) for dc in (-1, 0, 1)])


def neighbourhood_planes(grids: np.ndarray, agents: np.ndarray, goals: np.ndarray) -> np.ndarray:
    """E's input: (B, 3, 3, 3) float32 planes [free, blocked or off the grid, goal] of the 3x3
    cells centred on each agent."""
    count, height, width = grids.shape
    rows, cols = np.divmod(agents, width)
    r = rows[:, None] + _WINDOW[:, 0]
    c = cols[:, None] + _WINDOW[:, 1]
    inside = (r >= 0) & (r < height) & (c >= 0) & (c < width)
    rc, cc = np.clip(r, 0, height - 1), np.clip(c, 0, width - 1)
    blocked = ~inside | grids[np.arange(count)[:, None], rc, cc]
    goal = inside & (rc * width + cc == goals[:, None])
    planes = np.stack([~blocked & ~goal, blocked, goal], axis=1).astype(np.float32)
    return planes.reshape(count, 3, 3, 3)


def e_input(grids: np.ndarray, agents: np.ndarray, goals: np.ndarray) -> torch.Tensor:
    return torch.from_numpy(neighbourhood_planes(grids, agents, goals))
