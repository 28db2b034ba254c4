"""The views meet the APIs users plug them into: PettingZoo's parallel API, SB3's DQN and PPO."""

from __future__ import annotations

import numpy as np
import pytest
from pettingzoo.test import parallel_api_test
from stable_baselines3 import DQN, PPO

import sb3_pcdqn
from sb3_pcdqn import MinefieldParallelEnv, make_minefield_vec_env


def test_public_names_importable_from_package() -> None:
    for name in ("MinefieldParallelEnv", "make_minefield_vec_env", "PheromoneField", "MinefieldVecEnv"):
        assert hasattr(sb3_pcdqn, name)


@pytest.mark.parametrize(
    "knobs",
    [
        {},
        {"pheromone": False},
        {"actions": "turn5", "n_mines": 10},
        {"deposit": "trail", "attractor_rule": "proportional", "n_targets": 4, "id_encoding": "scalar"},
    ],
)
def test_parallel_api(knobs: dict) -> None:
    parallel_api_test(MinefieldParallelEnv(seed=0, **knobs), num_cycles=300)


def test_parallel_env_render_rgb_array() -> None:
    env = MinefieldParallelEnv(render_mode="rgb_array", seed=3, size=8, n_mines=4, n_agents=2)
    env.reset()
    img = env.render()
    assert img is not None and img.shape == (8 * 16, 8 * 16, 3) and img.dtype == np.uint8
    # mines are drawn dark: the centre pixel of every mine cell
    core = env.sim.core
    for x, y in zip(core.mine_x[0], core.mine_y[0]):
        assert img[(7 - y) * 16 + 8, x * 16 + 8].max() < 100


def test_parallel_env_episode_ends_with_all_agents_gone() -> None:
    env = MinefieldParallelEnv(seed=1)
    env.reset()
    rng = np.random.default_rng(0)
    outcomes = {}
    for _ in range(env.config.max_steps):
        actions = {a: int(rng.integers(8)) for a in env.agents}
        _, _, terms, truncs, infos = env.step(actions)
        for a in terms:
            if terms[a] or truncs[a]:
                outcomes[a] = infos[a]["outcome"]
        if not env.agents:
            break
    assert not env.agents
    assert sorted(outcomes) == env.possible_agents


def test_sb3_dqn_runs_2000_steps() -> None:
    env = make_minefield_vec_env(n_worlds=2, seed=0)
    model = DQN("MlpPolicy", env, learning_starts=200, buffer_size=5_000, batch_size=32, seed=0)
    model.learn(total_timesteps=2_000)
    assert model.num_timesteps >= 2_000
    assert len(model.ep_info_buffer) > 0  # built-in episode statistics reach SB3's logger


def test_sb3_ppo_runs_2000_steps() -> None:
    env = make_minefield_vec_env(n_worlds=2, seed=0, pheromone=False)
    model = PPO("MlpPolicy", env, n_steps=128, batch_size=64, n_epochs=2, seed=0)
    model.learn(total_timesteps=2_000)
    assert model.num_timesteps >= 2_000
