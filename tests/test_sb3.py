"""Stable-Baselines3 on ``gridbench/GridNav-v0``: its ``check_env`` on every observation kind,
and PPO trained through ``make_vec_env`` with the documented options (``dtype="uint8"`` for its
``CnnPolicy``, ``flatten=True`` for its ``MlpPolicy``)."""

from __future__ import annotations

import tempfile
import warnings

import gymnasium
import numpy as np
import pytest
import torch

import gridbench

pytest.importorskip("stable_baselines3", reason="Stable-Baselines3 is a dev dependency")
from stable_baselines3 import PPO  # noqa: E402
from stable_baselines3.common.env_checker import check_env  # noqa: E402
from stable_baselines3.common.env_util import make_vec_env  # noqa: E402
from stable_baselines3.common.preprocessing import is_image_space  # noqa: E402
from stable_baselines3.common.torch_layers import NatureCNN  # noqa: E402

DTYPE_WARNING = "is an image but its `dtype` is (float32)"
BOUNDS_WARNING = "upper and lower bounds are not in [0, 255]"
SIZE_WARNING = "minimal resolution for an image is 36x36"


def _check_env_warnings(**kwargs) -> list[str]:
    """The warnings SB3's check_env gives on the env made with ``kwargs``."""
    env = gymnasium.make(gridbench.ENV_ID, **kwargs)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env)
    return [str(w.message) for w in caught]


@pytest.mark.parametrize(
    "kwargs",
    [
        {"observation": "image", "dtype": "uint8"},
        {"observation": "grid", "flatten": True},
        {"observation": "grid", "dtype": "uint8", "flatten": True},
        {"observation": "image", "flatten": True},
    ],
)
def test_check_env_passes_without_a_warning(kwargs: dict) -> None:
    env = gymnasium.make(gridbench.ENV_ID, **kwargs)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env)


@pytest.mark.parametrize(
    ("kwargs", "expected"),
    [
        # The defaults (what gridbench's own learners use): float32 planes in [0, 1], which SB3
        # takes for badly scaled images; the grid is also too small for its CnnPolicy.
        ({"observation": "image"}, [DTYPE_WARNING, BOUNDS_WARNING]),
        ({"observation": "grid"}, [DTYPE_WARNING, BOUNDS_WARNING, SIZE_WARNING]),
        # An 8x8 uint8 grid is an image too small for the default CnnPolicy: flatten it for an
        # MLP, or give SB3 a features extractor of its own.
        ({"observation": "grid", "dtype": "uint8"}, [SIZE_WARNING]),
    ],
)
def test_check_env_warns_only_as_documented(kwargs: dict, expected: list[str]) -> None:
    messages = _check_env_warnings(**kwargs)
    assert len(messages) == len(expected), messages
    for message, part in zip(messages, expected, strict=True):
        assert part in message


@pytest.fixture
def one_torch_thread(tmp_path, monkeypatch):
    """These networks are tiny: one thread trains them as fast, and far faster on busy shared
    cores (measured here under load: 4 s against 19 s with two threads, for the MLP run). SB3's
    logger makes a folder in the temporary directory for every model: this test's, not /tmp."""
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


def _parameters(model: PPO) -> torch.Tensor:
    return torch.cat([p.detach().flatten().clone() for p in model.policy.parameters()])


def test_ppo_trains_an_mlp_on_the_flat_grid_through_make_vec_env(one_torch_thread) -> None:
    envs = make_vec_env(gridbench.ENV_ID, n_envs=4, seed=0, env_kwargs={"flatten": True})
    assert envs.observation_space.shape == (4 * 8 * 8,)
    model = PPO("MlpPolicy", envs, n_steps=256, batch_size=256, n_epochs=4, seed=0, device="cpu")
    before = _parameters(model)
    model.learn(total_timesteps=4096)
    assert model.num_timesteps >= 4096
    assert len(model.ep_info_buffer) > 0  # episodes ended (Monitor's records)
    assert not torch.equal(before, _parameters(model))
    obs = envs.reset()
    actions, _ = model.predict(obs, deterministic=True)
    assert actions.shape == (4,) and ((0 <= actions) & (actions < 4)).all()


def test_ppo_takes_the_uint8_image_with_its_cnn_policy_as_is(one_torch_thread) -> None:
    envs = make_vec_env(
        gridbench.ENV_ID, n_envs=2, seed=0, env_kwargs={"observation": "image", "dtype": "uint8"}
    )
    assert is_image_space(envs.observation_space, check_channels=False)
    model = PPO("CnnPolicy", envs, n_steps=64, batch_size=64, n_epochs=1, seed=0, device="cpu")
    # Channels first already: SB3 wraps no transposition around the env.
    assert model.env is envs
    assert isinstance(model.policy.features_extractor, NatureCNN)
    before = _parameters(model)
    model.learn(total_timesteps=256)
    assert model.num_timesteps >= 256
    assert not torch.equal(before, _parameters(model))
    obs = envs.reset()
    assert obs.dtype == np.uint8 and set(np.unique(obs)) <= {0, 255}
