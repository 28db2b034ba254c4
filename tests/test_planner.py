"""The planner baseline (sb3_pcdqn.baselines.planner): its distance maps by hand, its moves, its ceiling on
the paper's task, and its run folders through the grid CLI."""

from __future__ import annotations

import zipfile

import pandas as pd
from cli_helpers import run_cli

from sb3_pcdqn import make_minefield_vec_env
from sb3_pcdqn.baselines.planner import MEMBER, UNREACHABLE, Planner, distance_maps
from sb3_pcdqn.dqn.trials import TrialRecorder
from sb3_pcdqn.envs.records import outcome_rates
from sb3_pcdqn.experiments.schema.grid_file import parse_grid
from sb3_pcdqn.experiments.schema.learners import LEARNERS, Scripted

N_, NE, E, SE, S, SW, W, NW = range(8)


def _env(**knobs):
    base = dict(size=5, n_agents=1, n_mines=3, max_steps=20, min_start_distance=0, pheromone=False)
    base.update(knobs)
    env = make_minefield_vec_env(n_worlds=1, seed=0, **base)
    env.reset()
    return env


def test_distance_maps_by_hand() -> None:
    # 5x5, target (4, 2), a wall of mines at x = 2 for y = 1..3 (rows printed north up)
    env = _env()
    core = env.sim.core
    core.set_layout(0, mines=[(2, 1), (2, 2), (2, 3)], starts=[(0, 2)], targets=[(4, 2)])
    D = distance_maps(core, 0)[0, 0]  # [y, x]
    assert D[2, 4] == 0 and D[2, 3] == 1 and D[0, 3] == 2
    assert (D[1:4, 2] == UNREACHABLE).all()  # the mines
    # from (0, 2) or (1, 2): round the wall by (1, 3), (2, 4), (3, 3), 4 moves either way ((2, 4) is two
    # rows above (1, 2)); the south side, by (2, 0), is as long
    assert D[2, 0] == 4 and D[2, 1] == 4 and D[4, 2] == 2 and D[0, 2] == 2


def test_turn5_distances_count_the_turns() -> None:
    env = _env(actions="turn5", n_mines=0)
    core = env.sim.core
    core.set_layout(0, mines=[], starts=[(0, 2)], targets=[(2, 2)])
    D = distance_maps(core, 0)[0]  # [heading, y, x]
    assert D[E, 2, 0] == 2  # facing the target: two steps straight on
    assert D[N_, 2, 0] == 2  # a 90-degree turn is one action: E then E
    # facing west at (0, 2): W is off the field (stays, heading W); turning +90 from W faces N, etc.;
    # the best is a left/right 90 to N or S (moving to (0, 3) / (0, 1)), then SE / NE to (1, 2), then E
    assert D[W, 2, 0] == 3


def test_the_planner_steps_round_mines_and_keeps_agents_apart() -> None:
    env = _env(n_agents=2, n_mines=1)
    core = env.sim.core
    # both agents are one diagonal step from the one target; both greedy moves land on it (arrivals
    # never collide), so both arrive in one step
    core.set_layout(0, mines=[(0, 0)], starts=[(1, 1), (3, 3)], targets=[(2, 2)])
    planner = Planner("MlpPolicy", env)
    actions = planner.actions()
    assert actions.tolist() == [NE, SW]
    # two agents west of the target at (4, 2), on (2, 2) and (2, 3): the nearer (agent 0, 2 moves) takes
    # the lowest of its best actions, NE to (3, 3); agent 1's best moves are E to (3, 3), now reserved,
    # and SE to (3, 2): it takes SE, and nobody collides
    core.set_layout(0, mines=[(0, 0)], starts=[(2, 2), (2, 3)], targets=[(4, 2)])
    planner = Planner("MlpPolicy", env)
    assert planner.actions().tolist() == [NE, SE]
    env.step(planner.actions())
    assert list(zip(core.x[0].tolist(), core.y[0].tolist())) == [(3, 3), (3, 2)]
    assert core.outcome[0].tolist() == [0, 0] and core.active[0].all()


def test_the_planner_reaches_the_ceiling_on_the_paper_s_task() -> None:
    env = make_minefield_vec_env(n_worlds=1, seed=0, n_agents=4, size=16, n_mines=15)
    planner, recorder = Planner("MlpPolicy", env, seed=0), TrialRecorder()
    planner.learn(300, callback=[recorder])
    assert len(recorder.records) >= 300 and planner.trials_done == len(recorder.records)
    rates = outcome_rates(recorder.records[:300])
    assert rates["arrived"] >= 0.997, rates
    assert planner.num_timesteps == 4 * sum(r.steps for r in recorder.records)


def test_the_planner_plays_turn5_and_many_agents() -> None:
    for knobs in (dict(n_agents=4, size=16, n_mines=10, actions="turn5"), dict(n_agents=16, size=16, n_mines=15)):
        env = make_minefield_vec_env(n_worlds=2, seed=1, **knobs)
        recorder = TrialRecorder()
        Planner("MlpPolicy", env).learn(60, callback=[recorder])
        assert outcome_rates(recorder.records[:60])["arrived"] >= 0.99, knobs


def test_grid_runs_the_planner_and_reports_its_share(tmp_path) -> None:
    grid = tmp_path / "g.yaml"
    grid.write_text(
        "name: g\nenv: {size: 8, n_agents: 2, n_mines: 3, max_steps: 20}\n"
        "algo: {learning_starts: 50, buffer_size: 1000, batch_size: 16, target_update_interval: 100}\n"
        "train: {trials: 20, interval: 10}\n"
        "variants:\n  dqn: {algo: {dueling: false, double_q: false, prioritized: false}}\n"
        "  planner: {learner: planner}\n"
        "grid:\n  variant: [dqn, planner]\n  seed: [0, 1]\n"
    )
    out = tmp_path / "out"
    result = run_cli(["grid", grid, "--out", out, "--jobs", "1", "--no-progress"], tmp_path)
    assert result.returncode == 0, result.stderr
    run = out / "runs" / "planner__seed=0"
    assert (run / "DONE").is_file()
    with zipfile.ZipFile(run / "model.zip") as archive:
        assert sorted(archive.namelist()) == sorted([MEMBER, "sb3_pcdqn.yaml"])
    summary = pd.read_csv(out / "summary.csv").set_index("variant")
    assert summary.loc["planner", "final_success_vs_planner"] == 1.0
    share = summary.loc["dqn", "final_success_iqm"] / summary.loc["planner", "final_success_iqm"]
    assert summary.loc["dqn", "final_success_vs_planner"] == share  # 2 seeds: the IQM is the mean
    refused = run_cli(["evaluate", run / "model.zip"], tmp_path)
    assert refused.returncode != 0
    assert "planner baseline, which has no network" in refused.stderr
    assert len(refused.stderr.strip().splitlines()) == 1


def test_the_planner_is_registered_without_a_network() -> None:
    planner = LEARNERS["planner"]
    assert isinstance(planner, Scripted) and not planner.has_network and planner.keys == {}
    assert planner.pack_key(parse_grid({"variants": {"p": {"learner": "planner"}}}).runs()[0].to_dict()) is None
