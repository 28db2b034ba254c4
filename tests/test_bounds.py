"""Bounded work: run limits of grid, train and tune files, packs of at most MAX_PACK_SEEDS seeds, and the
evaluation's agent-step budget (the zip's own bounds are cases of test_evaluate's hostile files)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest
import yaml
from cli_helpers import run_cli, tiny_tune

from sb3_pcdqn.errors import ConfigError
from sb3_pcdqn.experiments.evaluation.evaluate import MAX_AGENT_STEPS, agent_steps, evaluate
from sb3_pcdqn.experiments.running import grid as grid_module
from sb3_pcdqn.experiments.running import runner
from sb3_pcdqn.experiments.running.grid import run_grid
from sb3_pcdqn.experiments.schema.config import GridConfig
from sb3_pcdqn.experiments.schema.grid_file import MAX_RUNS, count_runs, load_grid, parse_grid
from sb3_pcdqn.experiments.tuning.tune_config import load_tune

TINY = {"env": {"size": 8, "n_agents": 2, "n_mines": 3, "max_steps": 20},
        "algo": {"learning_starts": 200, "buffer_size": 5000, "batch_size": 32},
        "train": {"trials": 40, "interval": 20, "n_worlds": 2}}


def _write(path: Path, data: dict[str, Any]) -> Path:
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def _never_expanded(monkeypatch: pytest.MonkeyPatch) -> None:
    def refuse(*args: Any) -> None:
        raise AssertionError("a run was resolved")

    monkeypatch.setattr(GridConfig, "_resolve", refuse)


# ---------------------------------------------------------------------------- the run limit
def test_the_count_is_the_product_of_the_axes_lengths() -> None:
    assert count_runs({"seed": [0, 1, 2], "env.n_mines": [1, 2]}, n_variants=3) == 18
    assert count_runs({"variant": ["a"], "seed": [0, 1]}, n_variants=3) == 2  # the axis, not the variants
    assert count_runs(None, n_variants=2) == 2 and count_runs("junk", n_variants=1) == 1
    assert count_runs({f"env.k{i}": list(range(100)) for i in range(20)}, 1) == 10**15 + 1  # counted no further


def test_a_file_of_a_million_runs_is_refused_before_a_run_is_resolved(tmp_path, monkeypatch) -> None:
    """Three 100-value axes: refused in one line with the count, no run resolved (so at once)."""
    _never_expanded(monkeypatch)
    axes = {"seed": list(range(100)), "env.n_mines": list(range(100)),
            "algo.learning_rate": [1e-4 * (i + 1) for i in range(100)]}
    path = _write(tmp_path / "big.yaml", {"name": "big", "grid": axes})
    with pytest.raises(ConfigError, match=r"big\.yaml:2: grid: the grid expands to 1000000 runs \(the product of "
                                          r"its axes' lengths\), more than the limit of 10000; split it, or raise "
                                          r"the limit with --max-runs N") as error:
        load_grid(path)
    assert "\n" not in str(error.value)
    extra = ("gamma", "tau", "exploration_fraction", "exploration_final_eps")
    huge = {**axes, **{f"algo.{k}": [0.001 * (i + 1) for i in range(100)] for k in extra},
            "train.trials": [1000 + i for i in range(100)]}
    with pytest.raises(ConfigError, match=r"expands to more than 10\*\*15 runs"):
        load_grid(_write(tmp_path / "huge.yaml", {"name": "huge", "grid": huge}))


def test_the_limit_counts_variants_and_can_be_raised() -> None:
    data = {"variants": {"a": {}, "b": {}, "c": {}}, "grid": {"seed": [0, 1]}, **TINY}
    assert MAX_RUNS == 10_000 and len(parse_grid(data).runs()) == 6
    with pytest.raises(ConfigError, match="expands to 6 runs .*more than the limit of 5"):
        parse_grid(data, max_runs=5)
    assert len(parse_grid(data, max_runs=6).runs()) == 6


def test_grid_train_and_tune_refuse_a_file_beyond_the_limit_in_one_line(tmp_path) -> None:
    grid = _write(tmp_path / "g.yaml", {"name": "g", **TINY, "grid": {"seed": [0, 1, 2]}})
    tune = _write(tmp_path / "t.yaml", {**tiny_tune("t"), "grid": {"seed": [0, 1, 2]}})
    for verb, path in (("grid", grid), ("train", grid), ("tune", tune)):
        out = tmp_path / f"out-{verb}"
        result = run_cli([verb, path, "--max-runs", 2, "--out", out, "--no-progress"], tmp_path)
        assert result.returncode == 2, result.stderr
        line = path.read_text().splitlines().index("grid:") + 1
        assert result.stderr.strip() == (f"sb3-pcdqn {verb}: error: {path}:{line}: grid: the "
                                         "grid expands to 3 runs (the product of its axes' lengths), more than the "
                                         "limit of 2; split it, or raise the limit with --max-runs N (max_runs= in "
                                         "Python)"), result.stderr
        assert not out.exists()
    with pytest.raises(ConfigError, match="expands to 3 runs"):
        load_tune(tune, max_runs=2)
    assert load_tune(tune, max_runs=3).seeds == (0, 1, 2)
    assert "(default 10000)" in run_cli(["train", "--help"], tmp_path).stdout


# ---------------------------------------------------------------------------- packs
def test_a_cell_s_seeds_go_in_packs_of_at_most_max_pack_seeds() -> None:
    data = {"variants": {"a": {}, "b": {"env": {"n_mines": 4}}, "q": {"learner": "sb3_dqn"}},
            "grid": {"variant": ["a", "q", "b"], "seed": list(range(40))}, **TINY}
    units = runner.pack_units(parse_grid(data).runs())
    assert runner.MAX_PACK_SEEDS == 16
    sizes = [(unit[0].cell["variant"], len(unit)) for unit in units]
    assert sizes == [("a", 16), ("a", 16), ("a", 8), *[("q", 1)] * 40, ("b", 16), ("b", 16), ("b", 8)]
    assert [r.seed for r in units[1]] == list(range(16, 32))
    assert [len(u) for u in grid_module._units(parse_grid(data).runs(), pack=True)][:6] == [16] * 4 + [8, 8]


def test_split_packs_give_the_bytes_of_one_by_one(tmp_path, monkeypatch) -> None:
    """Three seeds in packs of two (a pack of two, then one alone): the same files as three lone runs."""
    grid = parse_grid({"name": "split", **TINY, "grid": {"seed": [0, 1, 2]}})
    run_grid(grid, tmp_path / "alone", progress=False, report=False, pack=False)
    monkeypatch.setattr(runner, "MAX_PACK_SEEDS", 2)
    sizes: list[int] = []

    def spy(runs: list[Any], *args: Any, **kwargs: Any) -> Any:
        sizes.append(len(runs))
        return runner.run_pack(runs, *args, **kwargs)

    monkeypatch.setattr(grid_module, "run_pack", spy)
    run_grid(grid, tmp_path / "packed", progress=False, report=False)
    assert sizes == [2]
    for run in grid.runs():
        for name in ("trials.csv", "config.yaml"):
            a, b = (tmp_path / kind / "runs" / run.run_id / name for kind in ("alone", "packed"))
            assert a.read_bytes() == b.read_bytes(), (run.run_id, name)
    with pytest.raises(ValueError, match="a pack trains at most 2 seeds, got 3"):
        runner.build_pack(grid.runs())


# ---------------------------------------------------------------------------- the evaluation's budget
@pytest.fixture(scope="module")
def model_zip(tmp_path_factory) -> Path:
    from sb3_pcdqn.envs.vec_env import MinefieldVecEnv
    from sb3_pcdqn.experiments.running.runner import build_model, save_model

    run = parse_grid({"name": "ev", "env": TINY["env"]}).runs()[0]
    model = build_model(run, MinefieldVecEnv(run.env, n_worlds=1, seed=0), device="cpu")
    path = tmp_path_factory.mktemp("ev") / "model.zip"
    save_model(model, run, path)
    return path


def test_agent_steps_by_hand() -> None:
    from sb3_pcdqn.envs.config import MinefieldConfig

    task = MinefieldConfig(n_agents=4, max_steps=30)
    assert agent_steps(100, 1, task) == 100 * 30 * 4
    assert agent_steps(100, 16, task) == 7 * 30 * 16 * 4  # ceil(100 / 16) = 7 steps of trials, all 64 agents
    assert agent_steps(100, 16, task, gif=True) == (7 * 30 + 600) * 16 * 4
    assert MAX_AGENT_STEPS == 50_000_000


def test_an_evaluation_beyond_the_budget_is_refused_before_it_runs(model_zip, tmp_path, monkeypatch) -> None:
    import sb3_pcdqn.experiments.evaluation.evaluate as evaluate_module

    def refuse(*args: Any, **kwargs: Any) -> None:
        raise AssertionError("the evaluation ran")

    monkeypatch.setattr(evaluate_module, "run_trials", refuse)
    with pytest.raises(ValueError, match=r"^1000000000 trials in 1 worlds of 2 agents \(max_steps 20\) may take "
                                         r"40000000000 agent-steps, more than the evaluation budget of 50000000; pass "
                                         r"fewer trials, or raise the budget with --max-agent-steps N"):
        evaluate(model_zip, trials=10**9, seed=0)
    with pytest.raises(ValueError, match=r"^11 trials .*\(max_steps 20, and the GIF\) may take 1640 agent-steps.* "
                                         r"budget of 1000;"):
        evaluate(model_zip, trials=11, seed=0, gif_path=tmp_path / "a.gif", max_agent_steps=1000)
    with pytest.raises(ValueError, match="max_agent_steps must be a positive integer, got 0"):
        evaluate(model_zip, trials=1, seed=0, max_agent_steps=0)
    monkeypatch.undo()
    assert len(evaluate(model_zip, trials=25, seed=0, max_agent_steps=1000)["records"]) == 25  # 25 x 20 x 2


def test_the_evaluate_verb_takes_the_budget_flag(model_zip, tmp_path) -> None:
    result = run_cli(["evaluate", model_zip, "--trials", 26], tmp_path)
    assert result.returncode == 0, result.stderr
    result = run_cli(["evaluate", model_zip, "--trials", 26, "--max-agent-steps", 1000], tmp_path)
    assert result.returncode == 2 and result.stderr.count("\n") == 1, result.stderr
    assert "may take 1040 agent-steps, more than the evaluation budget of 1000" in result.stderr


@pytest.mark.parametrize("envkw", [{}, {"n_agents": 3, "actions": "turn5"}])
def test_the_policy_limit_counts_every_number_of_the_network(envkw) -> None:
    """saved_numbers, which sets how much of policy.pth is read, is the state dict's exact size."""
    from sb3_pcdqn.envs.config import MinefieldConfig
    from sb3_pcdqn.envs.vec_env import make_minefield_vec_env
    from sb3_pcdqn.experiments.schema.learners import LEARNERS, Learner
    from sb3_pcdqn.experiments.schema.network_size import saved_numbers

    env = make_minefield_vec_env(n_worlds=1, seed=0, **envkw)
    task = MinefieldConfig.from_kwargs(**envkw)
    for name, learner in LEARNERS.items():
        if not isinstance(learner, Learner):
            continue
        for algo in ({}, {"dueling": False}, {"dueling_net_arch": [32, 16]}, {"distributional": True},
                     {"distributional": True, "dueling_net_arch": [8]}, {"net_arch": []},
                     {"net_arch": [64, 32], "dueling": False, "distributional": True, "n_quantiles": 7}):
            kwargs = learner.network_kwargs({k: v for k, v in algo.items() if k in learner.network})
            policy = learner.build_policy(env.observation_space, env.action_space, kwargs)
            numbers = saved_numbers(learner, task, kwargs)
            assert sum(t.numel() for t in policy.state_dict().values()) == numbers, (name, algo)
