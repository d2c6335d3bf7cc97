"""The networks of planners/dqn: every shape of the paper's Table 1, and the other networks."""

from __future__ import annotations

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from planners.dqn.networks import (  # noqa: E402
    DenseQNetwork,
    ENetwork,
    PlainQNetwork,
    neighbourhood_planes,
    q_input,
)

# Table 1 as (layer, H x W x C); shapes here are (C, H, W).
TABLE_1 = [
    ("input", (4, 80, 80)),
    ("conv1", (32, 20, 20)),
    ("pooling", (32, 20, 20)),
    ("dense1", (80, 20, 20)),
    ("transition1", (40, 10, 10)),
    ("dense2", (136, 10, 10)),
    ("transition2", (68, 5, 5)),
    ("dense3", (164, 5, 5)),
    ("transition3", (82, 5, 5)),
    ("fc", (256,)),
    ("output", (4,)),
]


def test_dense_network_has_every_shape_of_table_1():
    net = DenseQNetwork("image", 8, 8).eval()
    with torch.no_grad():
        shapes = net.shapes(torch.zeros(2, 4, 80, 80))
    assert shapes == TABLE_1


def test_dense_blocks_have_three_layers_of_1x1_then_3x3_convs_with_batch_norm():
    net = DenseQNetwork("image", 8, 8)
    blocks = [net.features[i] for i in (0, 2, 4)]
    for block, growth in zip(blocks, (16, 32, 32), strict=True):
        assert len(block) == 3
        for layer in block:
            one, three = layer.body
            assert one[0].kernel_size == (1, 1) and three[0].kernel_size == (3, 3)
            assert three[0].out_channels == growth
            assert isinstance(one[1], torch.nn.BatchNorm2d) and isinstance(one[2], torch.nn.ReLU)


@pytest.mark.parametrize(
    "size, after",
    [
        (8, [(80, 8, 8), (40, 4, 4), (68, 2, 2), (82, 2, 2)]),
        (5, [(80, 5, 5), (40, 3, 3), (68, 2, 2), (82, 2, 2)]),
    ],
)
def test_dense_grid_network_keeps_the_structure_at_cell_resolution(size, after):
    net = DenseQNetwork("grid", size, size).eval()
    with torch.no_grad():
        shapes = dict(net.shapes(torch.zeros(3, 4, size, size)))
    assert shapes["conv1"] == (32, size, size) and shapes["pooling"] == (32, size, size)
    assert [shapes[k] for k in ("dense1", "transition1", "transition2", "transition3")] == after
    assert shapes["fc"] == (256,) and shapes["output"] == (4,)


@pytest.mark.parametrize("observation, shape", [("image", (2, 4, 80, 80)), ("grid", (2, 4, 8, 8))])
def test_plain_network_outputs_four_q_values(observation, shape):
    net = PlainQNetwork(observation, 8, 8).eval()
    with torch.no_grad():
        assert net(torch.zeros(shape)).shape == (2, 4)


def test_plain_image_network_is_nature_dqn():
    convs = [m for m in PlainQNetwork("image", 8, 8).modules() if isinstance(m, torch.nn.Conv2d)]
    assert [(c.kernel_size[0], c.stride[0], c.out_channels) for c in convs] == [
        (8, 4, 32),
        (4, 2, 64),
        (3, 1, 64),
    ]


def test_e_network_sees_the_3x3_neighbourhood():
    grid = np.zeros((1, 5, 5), dtype=bool)
    grid[0, 1, 2] = True  # above the agent at (2, 2)
    planes = neighbourhood_planes(grid, np.array([12]), np.array([13]))  # goal right of agent
    assert planes.shape == (1, 3, 3, 3)
    free, blocked, goal = planes[0]
    assert blocked[0, 1] == 1 and goal[1, 2] == 1 and free[1, 1] == 1
    assert (free + blocked + goal == 1).all()
    # In a corner, the cells off the grid count as blocked.
    corner = neighbourhood_planes(grid, np.array([0]), np.array([24]))[0]
    assert corner[1][0].all() and corner[1][:, 0].all() and corner[1][1, 1] == 0
    with torch.no_grad():
        assert ENetwork().eval()(torch.from_numpy(planes)).shape == (1, 4)


def test_image_input_is_the_upscaled_grid_planes():
    grid = np.zeros((1, 8, 8), dtype=bool)
    grid[0, 3, 4] = True
    x = q_input(grid, np.array([0]), np.array([63]), "image")
    assert x.shape == (1, 4, 80, 80)
    assert x[0, 1, 30:40, 40:50].all() and x[0, 1].sum() == 100
    assert x[0, 2, :10, :10].all() and x[0, 3, 70:, 70:].all()
