"""PackedPCDQN (sb3_pcdqn.dqn.packed): S seeds in one process, each bit for bit as if trained alone."""

from __future__ import annotations

import numpy as np
import pytest
import torch as th

from sb3_pcdqn import PCDQN, make_minefield_vec_env
from sb3_pcdqn.dqn.packed import PackedPCDQN
from sb3_pcdqn.dqn.trials import TrialRecorder
from sb3_pcdqn.errors import DivergenceError
from sb3_pcdqn.experiments.schema.learners import LEARNERS

TASK = dict(size=8, n_agents=2, n_mines=3)
ALGO = dict(learning_starts=100, batch_size=16, target_update_interval=200, net_arch=[16])


def _build(seed: int, worlds: int = 1, **algo) -> PCDQN:
    env = make_minefield_vec_env(n_worlds=worlds, seed=seed, **TASK)
    return LEARNERS["pcdqn"].build({**ALGO, **algo}, env, seed, device="cpu")  # type: ignore[return-value]


def _alone(seed: int, trials: int, worlds: int = 1, **algo) -> tuple[PCDQN, list]:
    model, recorder = _build(seed, worlds, **algo), TrialRecorder()
    model.learn(total_trials=trials, callback=[recorder])
    return model, recorder.records[:trials]


def _weights(model: PCDQN) -> th.Tensor:
    return th.cat([p.detach().reshape(-1) for p in model.q_net.parameters()])


@pytest.mark.parametrize(("worlds", "algo"), [
    (1, {}),
    (2, {}),
    (1, {"buffer_size": 300}),  # the buffers wrap around
    (1, {"n_steps": 3}),  # each buffer folds its own n-step rows
    (1, {"prioritized": False, "double_q": False, "dueling": False}),
    (1, {"distributional": True, "n_quantiles": 5}),  # the quantile head
    (1, {"dueling_net_arch": [8]}),  # a network the kernel does not cover: the autograd reference
])
def test_each_seed_of_a_pack_trains_as_if_alone(worlds: int, algo: dict) -> None:
    seeds, trials = [3, 5, 8], 120
    pack = PackedPCDQN([_build(s, worlds, **algo) for s in seeds],
                       make_minefield_vec_env(n_worlds=3 * worlds, seed=seeds, **TASK))
    runs = pack.learn(trials)
    for seed, run in zip(seeds, runs):
        alone, records = _alone(seed, trials, worlds, **algo)
        assert run.error is None and run.done
        assert run.records[:trials] == records
        assert (run.model.num_timesteps, run.model._n_updates) == (alone.num_timesteps, alone._n_updates)
        assert th.equal(_weights(run.model), _weights(alone))
        assert run.model.exploration_rate == alone.exploration_rate


def test_a_pack_of_one_is_the_single_learner() -> None:
    run = PackedPCDQN([_build(4)], make_minefield_vec_env(n_worlds=1, seed=[4], **TASK)).learn(80)[0]
    alone, records = _alone(4, 80)
    assert run.records[:80] == records and th.equal(_weights(run.model), _weights(alone))


def test_finish_is_reported_per_seed_and_the_model_saves_and_loads(tmp_path) -> None:
    seeds = [1, 2]
    finished: list[int] = []

    def on_finish(position: int, run) -> None:
        finished.append(position)
        run.model.save(tmp_path / f"seed{position}.zip")

    pack = PackedPCDQN([_build(s) for s in seeds], make_minefield_vec_env(n_worlds=2, seed=seeds, **TASK))
    runs = pack.learn(60, on_finish=on_finish)
    assert sorted(finished) == [0, 1]
    for position, run in enumerate(runs):
        loaded = PCDQN.load(tmp_path / f"seed{position}.zip")
        obs = np.random.default_rng(position).uniform(-1, 1, (20, 32)).astype(np.float32)
        np.testing.assert_array_equal(loaded.predict(obs, deterministic=True)[0],
                                      run.model.predict(obs, deterministic=True)[0])
        param = next(loaded.q_net.parameters())
        assert float(loaded.policy.optimizer.state[param]["step"]) == run.model._n_updates


def _members(path) -> dict[str, bytes]:
    import zipfile

    with zipfile.ZipFile(path) as archive:
        return {name: archive.read(name) for name in ("policy.pth", "policy.optimizer.pth")}


def test_a_packed_seed_s_zip_holds_that_seed_alone(tmp_path) -> None:
    """The networks and the Adam state a packed seed saves are the bytes that seed saves when trained alone:
    nothing of the other seeds travels with it (its tensors are its own, not views of the pack's)."""
    seeds = [3, 5, 8]

    def on_finish(position: int, run) -> None:
        run.model.save(tmp_path / f"packed{position}.zip")

    PackedPCDQN([_build(s) for s in seeds], make_minefield_vec_env(n_worlds=3, seed=seeds, **TASK)).learn(
        60, on_finish=on_finish)
    for position in (0, 2):
        alone, _ = _alone(seeds[position], 60)
        alone.save(tmp_path / f"alone{position}.zip")
        packed, single = _members(tmp_path / f"packed{position}.zip"), _members(tmp_path / f"alone{position}.zip")
        for name in packed:
            assert packed[name] == single[name], name


def test_a_diverging_seed_stops_alone() -> None:
    seeds = [0, 1]
    models = [_build(s) for s in seeds]
    with th.no_grad():  # seed 1's Q-values are 1e9 everywhere: its first loss is beyond the limit
        for net in (models[1].q_net, models[1].q_net_target):
            layer = [m for m in net.modules() if isinstance(m, th.nn.Linear)][-1]
            layer.weight.zero_()
            layer.bias.fill_(1e9)
    runs = PackedPCDQN(models, make_minefield_vec_env(n_worlds=2, seed=seeds, **TASK)).learn(60)
    assert isinstance(runs[1].error, DivergenceError) and "at gradient step 1 " in str(runs[1].error)
    assert runs[0].error is None
    _, records = _alone(0, 60)
    assert runs[0].records[:60] == records


def test_mismatched_models_are_refused() -> None:
    env = make_minefield_vec_env(n_worlds=3, seed=[0, 1, 2], **TASK)
    with pytest.raises(ValueError, match="slots"):
        PackedPCDQN([_build(0), _build(1)], env)


# ------------------------------------------------------------------------------------------ tune
@pytest.mark.parametrize("seeds, pack_size", [([0, 1], 16), ([0, 1, 2], 2)])  # one pack; a pack of two, then one
def test_a_tune_trial_with_packed_seeds_reports_and_prunes_as_one_by_one(tmp_path, monkeypatch, seeds,
                                                                        pack_size) -> None:
    """The same study (random sampler, median pruner that prunes) with packed and sequential seeds."""
    import optuna
    import yaml

    from sb3_pcdqn.experiments.running import runner
    from sb3_pcdqn.experiments.tuning import tune as tune_module
    from sb3_pcdqn.experiments.tuning.tune_config import load_tune

    monkeypatch.setattr(runner, "MAX_PACK_SEEDS", pack_size)
    monkeypatch.setattr(tune_module, "MAX_PACK_SEEDS", pack_size)

    path = tmp_path / "t.yaml"
    path.write_text(yaml.safe_dump({
        "name": "packtune", "env": {"size": 8, "n_agents": 2, "n_mines": 3},
        "algo": {"learning_starts": 200, "buffer_size": 5000, "batch_size": 32},
        "train": {"trials": 40, "interval": 10, "n_worlds": 2}, "grid": {"seed": seeds},
        "search": {"env.max_steps": {"choices": [2, 40]}},
        "tune": {"sampler": "random", "pruner": "median", "seed": 0, "startup_trials": 1, "objective_trials": 20},
    }))
    tune = load_tune(path)

    def study_table() -> list[tuple]:
        study = optuna.create_study(direction="maximize", sampler=optuna.samplers.RandomSampler(seed=0),
                                    pruner=optuna.pruners.MedianPruner(n_startup_trials=1, n_warmup_steps=2))
        study.optimize(tune_module._objective(tune, 4), n_trials=4, catch=(DivergenceError,))
        return [(t.state, t.value, t.params, t.intermediate_values) for t in study.trials]

    sizes: list[int] = []
    build_pack = tune_module.build_pack
    monkeypatch.setattr(tune_module, "build_pack", lambda runs: sizes.append(len(runs)) or build_pack(runs))
    packed = study_table()
    assert max(sizes) == min(len(seeds), pack_size) and (pack_size >= len(seeds) or 1 in sizes), sizes
    monkeypatch.setattr(tune_module, "pack_key", lambda run: None)
    sequential = study_table()
    assert packed == sequential
    assert optuna.trial.TrialState.PRUNED in {row[0] for row in packed}
