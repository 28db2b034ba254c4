"""A diverging run stops with a message that names the run and the step, and leaves no DONE."""

from __future__ import annotations

import subprocess
from pathlib import Path

import pytest
import torch as th
from cli_helpers import CLI

from sb3_pcdqn import PCDQN
from sb3_pcdqn.baselines import TrialDQN, TrialQRDQN
from sb3_pcdqn.dqn.trials import DivergenceGuard
from sb3_pcdqn.envs.vec_env import make_minefield_vec_env
from sb3_pcdqn.errors import DivergenceError

SMOKE_YAML = Path(__file__).resolve().parents[1] / "sb3_pcdqn" / "grids" / "smoke.yaml"


def test_train_with_an_absurd_learning_rate_names_the_run_and_the_step(tmp_path: Path) -> None:
    (tmp_path / "lr.yaml").write_text("algo: {learning_rate: 1.0e+30}\n")
    done = subprocess.run(CLI + ["train", str(SMOKE_YAML), "--override", "lr.yaml", "--trials", "60", "--out", "r",
                                 "--no-progress"], cwd=tmp_path, capture_output=True, text=True, timeout=180)
    assert done.returncode == DivergenceError.exit_status == 3  # a status of its own (sb3_pcdqn.errors)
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


def _last_linear(net: th.nn.Module) -> th.nn.Linear:
    return [m for m in net.modules() if isinstance(m, th.nn.Linear)][-1]


@pytest.mark.parametrize("bias, diverged", [(2.0e6, True), (9.0e5, False)])
def test_guard_stops_a_baseline_whose_q_values_are_absurd_but_finite(bias: float, diverged: bool) -> None:
    env = make_minefield_vec_env(n_worlds=1, seed=0, size=8, n_agents=2, n_mines=3)
    model = TrialDQN("MlpPolicy", env, learning_starts=10_000, seed=0, policy_kwargs={"net_arch": [16]})
    with th.no_grad():  # every Q-value is the bias plus a small term: just past, or just inside, the limit
        layer = _last_linear(model.q_net)
        layer.weight.zero_()
        layer.bias.fill_(bias)
    if diverged:
        with pytest.raises(DivergenceError, match=r"Q-values up to 2e\+06 \(beyond 1e\+06\) by timestep 2\b"):
            model.learn(total_timesteps=100, callback=DivergenceGuard(every=1))
    else:
        model.learn(total_timesteps=100, callback=DivergenceGuard(every=1))
        assert model.num_timesteps >= 100


def test_guard_reads_the_quantiles_of_qrdqn() -> None:
    env = make_minefield_vec_env(n_worlds=1, seed=0, size=8, n_agents=2, n_mines=3)
    model = TrialQRDQN("MlpPolicy", env, learning_starts=10_000, seed=0,
                       policy_kwargs={"net_arch": [16], "n_quantiles": 5})
    with th.no_grad():
        layer = _last_linear(model.quantile_net)
        layer.weight.zero_()
        layer.bias.fill_(-3.0e6)
    with pytest.raises(DivergenceError, match=r"Q-values up to 3e\+06"):
        model.learn(total_timesteps=100, callback=DivergenceGuard(every=1))


def test_sb3_dqn_with_an_absurd_learning_rate_is_stopped() -> None:
    """lr 1e30 keeps SB3's DQN finite for a while (Q-values of 1e20 and more): the magnitude check catches it."""
    env = make_minefield_vec_env(n_worlds=1, seed=0, size=8, n_agents=2, n_mines=3)
    model = TrialDQN("MlpPolicy", env, learning_starts=50, learning_rate=1e30, seed=0,
                     policy_kwargs={"net_arch": [16]})
    with pytest.raises(DivergenceError, match="the Q-network diverged"):
        model.learn(total_timesteps=4000)  # the guard added by learn looks every 500 calls
    assert model.num_timesteps <= 1000


def test_pcdqn_stops_on_a_finite_loss_beyond_the_limit() -> None:
    env = make_minefield_vec_env(n_worlds=1, seed=0, size=8, n_agents=2, n_mines=3)
    model = PCDQN("MlpPolicy", env, learning_starts=20, batch_size=8, seed=0, policy_kwargs={"net_arch": [16]})
    with th.no_grad():  # the last layer gives V and the advantages (eq. 5): all 1e9, so Q = V = 1e9 everywhere,
        for net in (model.q_net, model.q_net_target):  # TD errors of about (1 - gamma) * 1e9 = 1e7
            layer = _last_linear(net)
            layer.weight.zero_()
            layer.bias.fill_(1e9)
    with pytest.raises(DivergenceError, match=r"loss beyond 1e\+06 \([0-9.e+]+\) at gradient step 1 "):
        model.learn(total_timesteps=200)
