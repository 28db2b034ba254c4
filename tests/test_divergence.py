"""A diverging run stops with a message that names the run and the step, and leaves no DONE."""

from __future__ import annotations

import subprocess
from pathlib import Path

import pytest
import torch as th
from cli_helpers import CLI

from sb3_pcdqn.dqn.trials import DivergenceError, DivergenceGuard, TrialDQN
from sb3_pcdqn.envs.vec_env import make_minefield_vec_env

SMOKE_YAML = Path(__file__).resolve().parents[1] / "grids" / "smoke.yaml"


def test_train_with_an_absurd_learning_rate_names_the_run_and_the_step(tmp_path: Path) -> None:
    (tmp_path / "lr.yaml").write_text("algo: {learning_rate: 1.0e+30}\n")
    done = subprocess.run(CLI + ["train", str(SMOKE_YAML), "--override", "lr.yaml", "--trials", "60", "--out", "r",
                                 "--no-progress"], cwd=tmp_path, capture_output=True, text=True, timeout=180)
    assert done.returncode == 2
    last = done.stderr.strip().splitlines()[-1]
    assert last.startswith("sb3-pcdqn train: error: run pcdqn__seed=0: non-finite loss")
    assert "at gradient step" in last and "timestep" in last
    assert not (tmp_path / "r" / "DONE").exists() and not (tmp_path / "r" / "trials.csv").exists()


def test_guard_stops_a_baseline_whose_parameters_turned_non_finite() -> None:
    env = make_minefield_vec_env(n_worlds=1, seed=0, size=8, n_agents=2, n_mines=3)
    model = TrialDQN("MlpPolicy", env, learning_starts=10_000, seed=0, policy_kwargs={"net_arch": [16]})
    with th.no_grad():
        next(model.policy.parameters()).fill_(float("nan"))
    with pytest.raises(DivergenceError, match=r"non-finite Q-network parameters by timestep 2\b"):
        model.learn(total_timesteps=100, callback=DivergenceGuard(every=1))


def test_guard_lets_a_finite_run_finish() -> None:
    env = make_minefield_vec_env(n_worlds=1, seed=0, size=8, n_agents=2, n_mines=3)
    model = TrialDQN("MlpPolicy", env, learning_starts=10, seed=0, policy_kwargs={"net_arch": [16]})
    model.learn(total_timesteps=200, callback=DivergenceGuard(every=1))
    assert model.num_timesteps >= 200
