"""The learner registry: every learner is one entry, and config validation, the runner, ``evaluate`` and
the benchmarks all read it (sb3_pcdqn/experiments/schema/learners.py)."""

from __future__ import annotations

import dataclasses
import inspect
import math
import re
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from stable_baselines3 import DQN

from sb3_pcdqn.baselines import TrialDQN
from sb3_pcdqn.dqn.pcdqn import PCDQN
from sb3_pcdqn.dqn.policies import DEFAULT_NET_ARCH
from sb3_pcdqn.envs.vec_env import make_minefield_vec_env
from sb3_pcdqn.errors import ConfigError
from sb3_pcdqn.experiments.evaluation.evaluate import evaluate, load_policy
from sb3_pcdqn.experiments.running.runner import run_one
from sb3_pcdqn.experiments.schema.checks import integer
from sb3_pcdqn.experiments.schema.grid_file import parse_grid
from sb3_pcdqn.experiments.schema.learners import ALGO_SCHEMA, DQN_KEYS, LEARNERS, Learner, Scripted, q_chains, register

TASK: dict[str, Any] = {"size": 8, "n_agents": 2, "n_mines": 3, "max_steps": 20}
DQN_DEFAULTS = {k: p.default for k, p in inspect.signature(DQN.__init__).parameters.items()}
SMALL = {"learning_starts": 50, "buffer_size": 2000, "batch_size": 16, "net_arch": [16]}


def _env() -> Any:
    return make_minefield_vec_env(n_worlds=1, seed=0, **TASK)


@pytest.mark.parametrize("name", [name for name, learner in LEARNERS.items() if learner.has_network])
def test_each_learner_builds_its_class_and_policy(name: str) -> None:
    learner = LEARNERS[name]
    model = learner.build(SMALL, _env(), seed=3, device="cpu")
    assert isinstance(model, learner.algorithm_class()) and isinstance(model.policy, learner.policy_class())
    assert model.seed == 3 and model.policy_kwargs["net_arch"] == [16]
    # its saved weights are recognised as its own, and no other learner claims them
    state = model.policy.state_dict()
    claims = [n for n, other in LEARNERS.items()
              if isinstance(other, Learner) and all(re.match(other.weights, k) for k in state)]
    assert claims == [name]
    # evaluate's network (from the config alone) has the same tensors, of the same shapes
    policy = learner.build_policy(model.observation_space, model.action_space, learner.network_kwargs(SMALL))
    assert {k: v.shape for k, v in policy.state_dict().items()} == {k: v.shape for k, v in state.items()}


def test_network_defaults_fill_what_a_config_leaves_out() -> None:
    assert LEARNERS["pcdqn"].network_kwargs({}) == {"net_arch": list(DEFAULT_NET_ARCH), "dueling": True,
                                                   "dueling_net_arch": [], "distributional": False,
                                                   "n_quantiles": 50}
    assert LEARNERS["qrdqn"].network_kwargs({"net_arch": [8]}) == {"net_arch": [8], "n_quantiles": 50}
    model = LEARNERS["qrdqn"].build({"learning_starts": 50, "buffer_size": 100}, _env(), seed=0, device="cpu")
    assert {k: model.policy_kwargs[k] for k in ("net_arch", "n_quantiles")} == {"net_arch": [256], "n_quantiles": 50}
    assert model.quantile_net.n_quantiles == 50  # sb3-contrib's own default is 200


def test_baselines_take_pcdqns_defaults_for_what_they_share() -> None:
    pcdqn = LEARNERS["pcdqn"].build({"buffer_size": 100}, _env(), seed=0, device="cpu")
    for name in ("sb3_dqn", "qrdqn"):
        model = LEARNERS[name].build({"buffer_size": 100}, _env(), seed=0, device="cpu")
        for key in ("learning_starts", "batch_size", "gamma", "target_update_interval", "exploration_fraction",
                    "exploration_final_eps", "max_grad_norm", "train_freq"):
            assert getattr(model, key) == getattr(pcdqn, key), (name, key)
        assert model.learning_rate == pcdqn.learning_rate


def test_algo_schema_is_the_registry_by_key() -> None:
    assert ALGO_SCHEMA["learning_rate"].learners == ("pcdqn", "sb3_dqn", "qrdqn")
    assert ALGO_SCHEMA["n_steps"].learners == ("pcdqn", "sb3_dqn")
    assert ALGO_SCHEMA["dueling"].learners == ("pcdqn",) and ALGO_SCHEMA["n_quantiles"].learners == ("pcdqn", "qrdqn")
    assert set(ALGO_SCHEMA) == {k for learner in LEARNERS.values() for k in learner.keys}
    assert ALGO_SCHEMA["batch_size"].check.integer and not ALGO_SCHEMA["gamma"].check.integer


def test_the_registry_s_defaults_are_the_algorithms_own() -> None:
    """The registry states every default (the resolver reads ``gamma`` from it, not from a signature); they
    are PCDQN's constructor defaults and its policy's ``net_arch``, and the baselines' are PCDQN's too."""
    signature = inspect.signature(PCDQN.__init__).parameters
    pcdqn = LEARNERS["pcdqn"]
    for key, value in pcdqn.defaults.items():
        expected = pcdqn.network[key] if key in pcdqn.policy_keys else signature[key].default  # policy_kwargs
        assert value == expected and type(value) is type(expected), key
    assert pcdqn.defaults["net_arch"] == list(DEFAULT_NET_ARCH) and pcdqn.defaults["dueling_net_arch"] == []
    assert set(pcdqn.defaults) == set(pcdqn.keys)
    for name in ("sb3_dqn", "qrdqn"):
        entry = LEARNERS[name]
        assert set(entry.defaults) == set(entry.keys)
        assert all(entry.defaults[k] == pcdqn.defaults[k] for k in entry.keys), name
    assert LEARNERS["planner"].defaults == {} and not LEARNERS["planner"].has_network


def test_the_registry_knows_how_each_learner_packs_and_what_its_network_costs() -> None:
    from sb3_pcdqn.envs.config import MinefieldConfig
    from sb3_pcdqn.experiments.schema.network_size import network_cost, saved_numbers

    task = MinefieldConfig()  # obs_dim 34, 8 actions
    pcdqn, dqn, qr = LEARNERS["pcdqn"], LEARNERS["sb3_dqn"], LEARNERS["qrdqn"]
    assert isinstance(pcdqn, Learner) and isinstance(dqn, Learner) and isinstance(qr, Learner)
    assert pcdqn.pack == "sb3_pcdqn.dqn.packed:PackedPCDQN" and dqn.pack is None and qr.pack is None
    assert isinstance(LEARNERS["planner"], Scripted)
    run = parse_grid({"name": "g", "variants": {"a": {}, "b": {"learner": "sb3_dqn"}}, "grid": {"seed": [0, 1]}}).runs()
    keys = [LEARNERS[r.learner].pack_key(r.to_dict()) for r in run]
    assert keys[0] == keys[1] is not None and keys[2] is None and keys[3] is None
    # hand-counted: pcdqn [256] with the fused dueling head: 34*256 + 256*(8 + 1); weights and biases x2 nets
    kwargs = pcdqn.network_kwargs({"net_arch": [256]})
    assert network_cost(pcdqn, task, kwargs) == (34 * 256 + 256 * 9, 256)
    assert saved_numbers(pcdqn, task, kwargs) == 2 * (34 * 256 + 256 + 256 * 9 + 9)
    assert network_cost(dqn, task, {"net_arch": [64, 64]}) == (34 * 64 + 64 * 64 + 64 * 8, 64)
    assert network_cost(qr, task, {"net_arch": [64], "n_quantiles": 50}) == (34 * 64 + 64 * 400, 400)
    distributional = pcdqn.network_kwargs({"net_arch": [64], "distributional": True, "n_quantiles": 10})
    assert network_cost(pcdqn, task, distributional) == (34 * 64 + 64 * (80 + 10), 90)


# --- adding a learner: one entry -------------------------------------------------------------------------
#: a learner of a plugin: SB3's DQN with the trial budget, SB3's own defaults (not PCDQN's) and a [32]
#: trunk. Nothing else in the package is edited for it.
TINY_DQN = Learner(
    name="tiny_dqn",
    algorithm="sb3_pcdqn.baselines.dqn:TrialDQN",
    policy="stable_baselines3.dqn.policies:DQNPolicy",
    keys={**DQN_KEYS, "n_steps": integer(1, 1000)},
    network={"net_arch": [32]},
    policy_keys=("net_arch",),
    chains=q_chains,
    weights=r"q_net(_target)?\.q_net\.\d",
    description="a tiny_dqn network",
)


@pytest.fixture
def tiny_dqn() -> Iterator[Learner]:
    saved_learners, saved_keys = dict(LEARNERS), dict(ALGO_SCHEMA)
    register(TINY_DQN)
    yield TINY_DQN
    LEARNERS.clear()
    LEARNERS.update(saved_learners)
    ALGO_SCHEMA.clear()
    ALGO_SCHEMA.update(saved_keys)


def _grid(learner: str, **algo: Any) -> dict[str, Any]:
    return {"name": "plugin", "env": TASK, "algo": {"learning_starts": 50, "buffer_size": 2000, **algo},
            "train": {"trials": 30, "interval": 10}, "variants": {"v": {"learner": learner}}}


def test_a_registered_learner_is_validated_trained_and_evaluated(tiny_dqn: Learner, tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="does not apply to learner 'tiny_dqn'"):
        parse_grid({**_grid("tiny_dqn"), "variants": {"v": {"learner": "tiny_dqn", "algo": {"dueling": True}}}})
    with pytest.raises(ConfigError, match="must be one of pcdqn, sb3_dqn, qrdqn, planner, scripted, tiny_dqn"):
        parse_grid(_grid("tiny"))
    run = parse_grid(_grid("tiny_dqn")).runs()[0]
    assert run.learner == "tiny_dqn" and run.algo["net_arch"] == [32]  # its own default trunk
    info = run_one(run, tmp_path / "run")
    assert info["trials"] == 30 and (tmp_path / "run" / "DONE").is_file()
    model = TrialDQN.load(tmp_path / "run" / "model.zip", device="cpu")
    assert model.learning_rate == DQN_DEFAULTS["learning_rate"]  # SB3's default, not PCDQN's
    # evaluate builds the [32] network from the zip's config and reads the weights into it
    policy = load_policy(tmp_path / "run" / "model.zip", _env())
    assert policy.q_net.q_net[0].out_features == 32
    result = evaluate(tmp_path / "run" / "model.zip", trials=4, seed=0)
    assert len(result["records"]) == 4 and math.isclose(sum(result["rates"].values()), 1.0)


def test_register_refuses_a_taken_name_or_a_key_with_another_check(tiny_dqn: Learner) -> None:
    with pytest.raises(ValueError, match="'tiny_dqn' is registered already"):
        register(TINY_DQN)
    clash = dataclasses.replace(TINY_DQN, name="other", keys={"gamma": integer(0, 1)})
    with pytest.raises(ValueError, match="gamma"):
        register(clash)


@pytest.mark.parametrize("name", [name for name, learner in LEARNERS.items() if learner.has_network])
def test_a_lin_learning_rate_is_rl_zoo3_s_linear_schedule_to_zero(name: str) -> None:
    """``learning_rate: lin_0.002`` is 0.002 at the start, 0.001 halfway and 0 at the end of the run, and the
    optimizer steps with the schedule's value for the run's progress."""
    model = LEARNERS[name].build({**SMALL, "learning_rate": "lin_0.002"}, _env(), seed=0, device="cpu")
    assert [model.lr_schedule(p) for p in (1.0, 0.5, 0.0)] == [0.002, 0.001, 0.0]
    from stable_baselines3.common.callbacks import BaseCallback

    class Rates(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.rates: list[float] = []

        def _on_step(self) -> bool:
            self.rates.append(self.model.policy.optimizer.param_groups[0]["lr"])
            return True

    rates = Rates()
    model.learn(total_timesteps=400, callback=rates)  # 200 VecEnv steps of 2 agents; training from step 25
    trained = rates.rates[30:]
    assert all(a >= b for a, b in zip(trained, trained[1:])) and 0.0 <= trained[-1] < trained[0] < 0.002
    assert trained[0] == pytest.approx(0.002 * (1 - 31 / 200), abs=2e-5)  # set by the train() of step 30


@pytest.mark.parametrize("value", ["lin_0", "lin_-1", "lin_x", "lin_", "exp_0.1", "0", -1.0, True, "lin_inf"])
def test_a_learning_rate_that_is_no_rate_or_schedule_is_refused_by_name(value: Any) -> None:
    with pytest.raises(ConfigError, match=r"algo.learning_rate: must be a number in \(0, inf\), or 'lin_<number>'"):
        parse_grid({"algo": {"learning_rate": value}}).runs()
