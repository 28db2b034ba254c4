"""End to end: the installed ``sb3-pcdqn`` command on grids, runs, reports and saved models (README, Command line).

Every test runs the CLI as a user would, in a subprocess whose working folder is a pytest tmp folder.
One small copy of ``grids/smoke.yaml`` (40 trials instead of 60) is run once per module, with
``--jobs 2`` and ``--jobs 1`` side by side, and shared by the tests that only read its output.
"""

from __future__ import annotations

import base64
import csv
import io
import json
import os
import pathlib
import pickle
import re
import signal
import subprocess
import time
import zipfile
from pathlib import Path
from typing import Any

import pytest
import yaml
from cli_helpers import run_cases, run_cli, start_cli

from sb3_pcdqn.errors import GridBusyError

SMOKE_YAML = Path(__file__).resolve().parents[1] / "sb3_pcdqn" / "grids" / "smoke.yaml"

TRIALS_HEADER = "trial,world,steps,arrived,hit_mine,collision,timeout,team_return"
RUN_FILES = {"config.yaml", "trials.csv", "model.zip", "run.json", "DONE"}
# report.py: run_id, the cell axes (here: variant), seed, then INTERVAL_COLUMNS / the cell axes, then SUMMARY_COLUMNS
INTERVALS_HEADER = ("run_id,variant,seed,interval,trial_start,trial_end,success,hit_mine,timeout,collision,"
                    "mean_team_return,accumulated_return")
SUMMARY_HEADER = ("variant,seeds,trials_to_90,seeds_at_90,final_success_iqm,final_success_iqm_ci_low,"
                  "final_success_iqm_ci_high,final_hit_mine,final_collision,final_timeout,final_team_return,"
                  "final_success_vs_planner,final_success_vs_scripted")
REPORT_FILES = ("intervals.csv", "summary.csv", "fig8_outcomes.png", "fig9_accumulated_reward.png")
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
OUTCOMES = ("arrived", "hit_mine", "collision", "timeout")

TRIALS = 40  # train.trials of the module's grid (smoke.yaml has 60)
INTERVAL = 20
N_AGENTS = 2
RUN_IDS = {"pcdqn__seed=0", "pcdqn__seed=1", "d3qn_per__seed=0", "d3qn_per__seed=1"}


# ---------------------------------------------------------------------------- helpers
def _small_grid_text(trials: int = TRIALS, **changes: Any) -> str:
    """grids/smoke.yaml with ``train.trials`` (and any other top-level section entries) replaced."""
    data = yaml.safe_load(SMOKE_YAML.read_text())
    data["train"]["trials"] = trials
    for section, values in changes.items():
        data[section] = {**(data.get(section) or {}), **values} if isinstance(values, dict) else values
    return yaml.safe_dump(data, sort_keys=False)


def _rates(stdout: str) -> dict[str, float]:
    found = dict(re.findall(r"^\s+(\w+)\s+([0-9.]+)%$", stdout, flags=re.M))
    return {k: float(v) / 100 for k, v in found.items()}


def _read_csv(path: Path) -> tuple[str, list[dict[str, str]]]:
    text = path.read_text()
    return text.splitlines()[0], list(csv.DictReader(io.StringIO(text)))


def _done_runs(out: Path) -> set[str]:
    runs = out / "runs"
    return {p.name for p in runs.iterdir() if (p / "DONE").is_file()} if runs.is_dir() else set()


def _temp_files(root: Path) -> list[Path]:
    """Leftover temporary files (the writer's ``.NAME.tmp-PID-XXXXXXXX``)."""
    return [p for p in root.rglob("*") if p.name.startswith(".") and ".tmp" in p.name]


def _snapshot(root: Path) -> dict[str, bytes | None]:
    """Every path under ``root`` -> its bytes (None for a folder)."""
    return {str(p.relative_to(root)): (None if p.is_dir() else p.read_bytes()) for p in sorted(root.rglob("*"))}


def _kill(proc: subprocess.Popen[bytes]) -> None:
    if proc.poll() is None:
        os.kill(proc.pid, signal.SIGKILL)
    proc.communicate(timeout=60)


# ---------------------------------------------------------------------------- the shared grid
@pytest.fixture(scope="module")
def smoke(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """The 40-trial smoke grid run once with ``--jobs 2`` (``j2``) and once with ``--jobs 1`` (``j1``).

    Both run at the same time. Returns the folders, the CLI results and the bytes of every file just
    after the runs, so that tests that run the CLI on these folders again can compare with them.
    """
    root = tmp_path_factory.mktemp("smoke")
    grid = root / "smoke40.yaml"
    grid.write_text(_small_grid_text())
    procs = {jobs: start_cli(["grid", grid.name, "--out", f"j{jobs}", "--jobs", jobs, "--no-progress"], root)
             for jobs in (2, 1)}
    results = {}
    for jobs, proc in procs.items():
        out, err = proc.communicate(timeout=300)
        results[jobs] = (proc.returncode, out.decode(), err.decode())
        assert proc.returncode == 0, f"--jobs {jobs}: {err.decode()}"
    return {
        "root": root, "grid": grid, "j2": root / "j2", "j1": root / "j1", "results": results,
        "bytes": {jobs: _snapshot(root / f"j{jobs}") for jobs in (2, 1)},
    }


def test_grid_writes_a_finished_folder_per_run(smoke: dict[str, Any]) -> None:
    out = smoke["j2"]
    rc, stdout, stderr = smoke["results"][2]
    assert f"{out.name}: 4 runs done, 0 already finished, 0 failed" in stdout
    assert "Traceback" not in stderr
    assert {p.name for p in (out / "runs").iterdir()} == RUN_IDS
    for run_id in RUN_IDS:
        folder = out / "runs" / run_id
        assert {p.name for p in folder.iterdir()} == RUN_FILES, run_id
        config = yaml.safe_load((folder / "config.yaml").read_text())
        assert config["run_id"] == run_id
        assert f"{config['cell']['variant']}__seed={config['seed']}" == run_id
        assert config["train"]["trials"] == TRIALS and config["env"]["n_agents"] == N_AGENTS
        assert config["env"]["pheromone"] is (config["cell"]["variant"] == "pcdqn")
        info = json.loads((folder / "run.json").read_text())
        assert {"wall_time_s", "versions", "host"} <= set(info) and info["trials"] == TRIALS
        with zipfile.ZipFile(folder / "model.zip") as archive:
            assert {"data", "policy.pth", "sb3_pcdqn.yaml"} <= set(archive.namelist())
        # the completion marker is written last
        others = max((folder / name).stat().st_mtime_ns for name in RUN_FILES - {"DONE"})
        assert (folder / "DONE").stat().st_mtime_ns >= others


def test_trials_csv_has_the_documented_header_and_one_row_per_trial(smoke: dict[str, Any]) -> None:
    for run_id in RUN_IDS:
        path = smoke["j2"] / "runs" / run_id / "trials.csv"
        header, rows = _read_csv(path)
        assert header == TRIALS_HEADER
        assert len(rows) == TRIALS
        assert [int(r["trial"]) for r in rows] == list(range(TRIALS))
        for r in rows:
            assert sum(int(r[o]) for o in OUTCOMES) == N_AGENTS  # every agent has one outcome
            assert int(r["world"]) in (0, 1) and 1 <= int(r["steps"]) <= 20  # n_worlds 2, max_steps 20
            assert re.fullmatch(r"-?\d+\.\d{6}", r["team_return"])


def test_report_csvs_have_the_documented_columns_and_values(smoke: dict[str, Any]) -> None:
    files = smoke["bytes"][2]
    intervals_text = files["intervals.csv"].decode()
    assert intervals_text.splitlines()[0] == INTERVALS_HEADER
    intervals = list(csv.DictReader(io.StringIO(intervals_text)))
    assert len(intervals) == len(RUN_IDS) * (TRIALS // INTERVAL)
    for row in intervals:
        trials = list(csv.DictReader(io.StringIO(files[f"runs/{row['run_id']}/trials.csv"].decode())))
        start, end = int(row["trial_start"]), int(row["trial_end"])
        assert (start, end) == (int(row["interval"]) * INTERVAL, (int(row["interval"]) + 1) * INTERVAL)
        chunk = trials[start:end]
        for rate, count in (("success", "arrived"), ("hit_mine", "hit_mine"), ("timeout", "timeout"),
                            ("collision", "collision")):
            expected = sum(int(t[count]) for t in chunk) / (INTERVAL * N_AGENTS)
            assert float(row[rate]) == pytest.approx(expected, abs=1e-9), (row["run_id"], rate)
        returns = [float(t["team_return"]) for t in chunk]
        assert float(row["mean_team_return"]) == pytest.approx(sum(returns) / INTERVAL, abs=1e-6)
        accumulated = sum(float(t["team_return"]) for t in trials[:end])
        assert float(row["accumulated_return"]) == pytest.approx(accumulated, abs=1e-5)
        assert f"{row['variant']}__seed={row['seed']}" == row["run_id"]

    summary_text = files["summary.csv"].decode()
    assert summary_text.splitlines()[0] == SUMMARY_HEADER
    summary = list(csv.DictReader(io.StringIO(summary_text)))
    assert sorted(r["variant"] for r in summary) == ["d3qn_per", "pcdqn"]
    for row in summary:
        assert int(row["seeds"]) == 2
        last = [float(r["success"]) for r in intervals
                if r["variant"] == row["variant"] and int(r["interval"]) == TRIALS // INTERVAL - 1]
        assert float(row["final_success_iqm"]) == pytest.approx(sum(last) / 2, abs=1e-9)  # IQM of 2 = mean
        assert (float(row["final_success_iqm_ci_low"]) <= float(row["final_success_iqm"])
                <= float(row["final_success_iqm_ci_high"]))


def test_report_pngs_are_written(smoke: dict[str, Any]) -> None:
    for name in REPORT_FILES[2:]:
        data = smoke["bytes"][2][name]
        assert data[:8] == PNG_SIGNATURE and len(data) > 1000, name
    assert "intervals.csv" in smoke["results"][2][1] and "fig9_accumulated_reward.png" in smoke["results"][2][1]


def test_report_verb_rewrites_byte_identical_csvs(smoke: dict[str, Any]) -> None:
    out = smoke["j2"]
    for name in REPORT_FILES:
        (out / name).unlink()
    proc = run_cli(["report", out], smoke["root"])
    assert proc.returncode == 0, proc.stderr
    for name in REPORT_FILES:
        assert (out / name).is_file() and f"wrote {out / name}" in proc.stdout
        assert name in proc.stdout
    for name in ("intervals.csv", "summary.csv"):
        assert (out / name).read_bytes() == smoke["bytes"][2][name], name
    assert (out / "fig8_outcomes.png").read_bytes()[:8] == PNG_SIGNATURE
    assert _temp_files(out) == []


def test_rerun_skips_every_finished_run(smoke: dict[str, Any]) -> None:
    out = smoke["j2"]
    proc = run_cli(["grid", smoke["grid"].name, "--out", out.name, "--jobs", "2", "--no-progress"], smoke["root"])
    assert proc.returncode == 0, proc.stderr
    assert f"{out.name}: 0 runs done, 4 already finished, 0 failed" in proc.stdout
    for run_id in RUN_IDS:
        for name in RUN_FILES:  # nothing of a finished run is rewritten
            rel = f"runs/{run_id}/{name}"
            assert (out / rel).read_bytes() == smoke["bytes"][2][rel], rel
    log = json.loads((out / "grid.json").read_text())["invocations"]
    assert (log[-1]["done"], log[-1]["skipped"], log[-1]["failed"]) == (0, 4, [])


def test_jobs_1_and_jobs_2_give_the_same_bytes(smoke: dict[str, Any]) -> None:
    one, two = smoke["bytes"][1], smoke["bytes"][2]
    assert smoke["results"][1][0] == 0
    assert {p.name for p in (smoke["j1"] / "runs").iterdir()} == RUN_IDS
    for run_id in RUN_IDS:
        for name in ("trials.csv", "config.yaml"):
            rel = f"runs/{run_id}/{name}"
            assert one[rel] == two[rel], rel
    for name in ("intervals.csv", "summary.csv"):
        assert one[name] == two[name], name


# ---------------------------------------------------------------------------- evaluate
@pytest.fixture(scope="module")
def evaluated(smoke: dict[str, Any]) -> dict[str, Any]:
    """``evaluate`` of the pcdqn seed-0 model, 20 trials, seed 3, run twice."""
    model = smoke["j1"] / "runs" / "pcdqn__seed=0" / "model.zip"
    args = ["evaluate", model, "--trials", "20", "--seed", "3"]
    return {"model": model, "args": args, "procs": [run_cli(args, smoke["root"]) for _ in range(2)]}


def test_evaluate_prints_the_same_four_rates_twice(evaluated: dict[str, Any]) -> None:
    first, second = evaluated["procs"]
    assert first.returncode == 0 and second.returncode == 0, first.stderr
    assert first.stdout == second.stdout
    rates = _rates(first.stdout)
    assert sorted(rates) == sorted(OUTCOMES)
    assert sum(rates.values()) == pytest.approx(1.0, abs=2e-4)
    for value in rates.values():  # 20 trials x 2 agents: multiples of 1/40
        assert value * 40 == pytest.approx(round(value * 40), abs=1e-6)
    assert "20 greedy trials (seed 3)" in first.stdout


def test_evaluate_writes_csv_and_gif(evaluated: dict[str, Any], tmp_path: Path) -> None:
    proc = run_cli([*evaluated["args"], "--csv", "out/eval.csv", "--gif", "out/eval.gif"], tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert _rates(proc.stdout) == _rates(evaluated["procs"][0].stdout)
    header, rows = _read_csv(tmp_path / "out" / "eval.csv")
    assert header == TRIALS_HEADER
    assert [int(r["trial"]) for r in rows] == list(range(20))
    counts = {o: sum(int(r[o]) for r in rows) for o in OUTCOMES}
    assert {o: c / 40 for o, c in counts.items()} == pytest.approx(_rates(proc.stdout), abs=1e-4)
    gif = (tmp_path / "out" / "eval.gif").read_bytes()
    assert gif[:6] in (b"GIF89a", b"GIF87a")
    from PIL import Image

    with Image.open(tmp_path / "out" / "eval.gif") as image:
        assert image.n_frames > 1
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["eval.csv", "eval.gif"]


class _TouchOnUnpickle:
    """Unpickling this creates ``marker``: a stand-in for arbitrary code in a crafted zip."""

    def __init__(self, marker: pathlib.Path) -> None:
        self.marker = marker

    def __reduce__(self):  # type: ignore[no-untyped-def]
        return (pathlib.Path.touch, (pathlib.Path(self.marker),))


def test_evaluate_never_unpickles_a_crafted_zip_without_trust(evaluated: dict[str, Any], tmp_path: Path) -> None:
    marker = tmp_path / "pwned"
    with zipfile.ZipFile(evaluated["model"]) as archive:
        members = {name: archive.read(name) for name in archive.namelist()}
    data = json.loads(members["data"])
    key = "exploration_schedule" if ":serialized:" in data.get("exploration_schedule", {}) else next(
        k for k, v in data.items() if isinstance(v, dict) and ":serialized:" in v)
    data[key][":serialized:"] = base64.b64encode(pickle.dumps(_TouchOnUnpickle(marker))).decode()
    members["data"] = json.dumps(data).encode()
    crafted = tmp_path / "crafted" / "model.zip"  # no config.yaml beside it: the config comes from the zip
    crafted.parent.mkdir()
    with zipfile.ZipFile(crafted, "w") as archive:
        for name, raw in members.items():
            archive.writestr(name, raw)

    proc = run_cli(["evaluate", crafted, "--trials", "20", "--seed", "3"], tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert not marker.exists()
    assert _rates(proc.stdout) == _rates(evaluated["procs"][0].stdout)  # the same weights, the same trials

    # the payload is live: SB3's own reader of the data member runs it
    from stable_baselines3.common.save_util import json_to_data

    json_to_data(members["data"].decode())
    assert marker.exists()


# ---------------------------------------------------------------------------- train
def test_train_writes_a_run_and_refuses_to_replace_it_without_force(tmp_path: Path) -> None:
    (tmp_path / "grid.yaml").write_text(_small_grid_text())
    args = ["train", "grid.yaml", "--variant", "d3qn_per", "--seed", "1", "--trials", "30", "--out", "run",
            "--no-progress"]
    first = run_cli(args, tmp_path)
    assert first.returncode == 0, first.stderr
    run = tmp_path / "run"
    assert {p.name for p in run.iterdir()} == RUN_FILES
    header, rows = _read_csv(run / "trials.csv")
    assert header == TRIALS_HEADER and [int(r["trial"]) for r in rows] == list(range(30))
    config = yaml.safe_load((run / "config.yaml").read_text())
    assert (config["cell"], config["seed"], config["train"]["trials"]) == ({"variant": "d3qn_per"}, 1, 30)
    assert config["env"]["pheromone"] is False
    before = _snapshot(run)

    again = run_cli(args, tmp_path)
    assert again.returncode == 2
    assert "--force" in again.stderr and "Traceback" not in again.stderr
    assert len(again.stderr.strip().splitlines()) == 1
    assert _snapshot(run) == before

    (run / "stale.txt").write_text("left by an earlier run\n")
    forced = run_cli([*args, "--force"], tmp_path)
    assert forced.returncode == 0, forced.stderr
    assert {p.name for p in run.iterdir()} == RUN_FILES  # the folder was replaced, not added to
    assert (run / "trials.csv").read_bytes() == before["trials.csv"]  # one seed, the same bytes
    assert _temp_files(run) == []


# ---------------------------------------------------------------------------- resume, lock
def test_killed_grid_resumes_and_loses_only_the_run_in_flight(smoke: dict[str, Any], tmp_path: Path) -> None:
    grid = tmp_path / "grid.yaml"
    grid.write_text(smoke["grid"].read_text())  # the module's grid: its --jobs 1 folder is the reference
    out = tmp_path / "out"
    args = ["grid", grid.name, "--out", out.name, "--jobs", "1", "--no-progress"]
    proc = start_cli(args, tmp_path)
    deadline = time.monotonic() + 120
    try:
        while not _done_runs(out):
            assert proc.poll() is None, f"the grid ended before it could be killed: {proc.communicate()}"
            assert time.monotonic() < deadline, "no run finished in 120 s"
            time.sleep(0.005)
    finally:
        _kill(proc)
    assert proc.returncode == -signal.SIGKILL
    finished = _done_runs(out)
    assert 1 <= len(finished) < len(RUN_IDS), "the kill came too late to test a resume"
    started = {p.name for p in (out / "runs").iterdir()}
    assert len(started - finished) <= 1  # --jobs 1: one run in flight at most
    kept = {run_id: _snapshot(out / "runs" / run_id) for run_id in finished}

    rerun = run_cli(args, tmp_path)
    assert rerun.returncode == 0, rerun.stderr
    n = len(finished)
    assert f"{out.name}: {len(RUN_IDS) - n} runs done, {n} already finished, 0 failed" in rerun.stdout
    assert _done_runs(out) == RUN_IDS
    log = json.loads((out / "grid.json").read_text())["invocations"]
    assert len(log) == 1  # the killed invocation never logged
    assert (log[0]["done"], log[0]["skipped"]) == (len(RUN_IDS) - n, n)  # each run done exactly once
    for run_id in RUN_IDS:
        header, rows = _read_csv(out / "runs" / run_id / "trials.csv")
        assert header == TRIALS_HEADER and len(rows) == TRIALS
        indices = [int(r["trial"]) for r in rows]
        assert len(set(indices)) == len(indices) and indices == list(range(TRIALS))
        # a restarted run gives the bytes of one never interrupted
        reference = smoke["bytes"][1][f"runs/{run_id}/trials.csv"]
        assert (out / "runs" / run_id / "trials.csv").read_bytes() == reference, run_id
    for run_id, files in kept.items():
        assert _snapshot(out / "runs" / run_id) == files, run_id  # finished runs were not touched
    assert _temp_files(out) == []
    assert (out / "summary.csv").read_bytes() == smoke["bytes"][1]["summary.csv"]


def test_second_grid_process_on_one_folder_is_refused(tmp_path: Path) -> None:
    grid = tmp_path / "long.yaml"
    grid.write_text(_small_grid_text(trials=3000, grid={"variant": ["pcdqn"], "seed": [0]}))  # ~40 s of work
    args = ["grid", grid.name, "--out", "out", "--jobs", "1", "--no-progress"]
    first = start_cli(args, tmp_path)
    try:
        deadline = time.monotonic() + 60
        while not ((tmp_path / "out" / ".lock").exists() and list((tmp_path / "out").glob("runs/*/config.yaml"))):
            assert first.poll() is None, f"the first grid ended early: {first.communicate()}"
            assert time.monotonic() < deadline, "the first grid never started a run"
            time.sleep(0.02)
        second = run_cli(args, tmp_path, timeout=60)
        still_running = first.poll() is None
    finally:
        _kill(first)
    assert still_running, "the first grid finished before the second was refused: inconclusive"
    assert second.returncode == GridBusyError.exit_status == 4  # busy: try again later, not a usage error
    assert "another sb3-pcdqn process (grid or tune) is working on" in second.stderr and "out" in second.stderr
    assert len(second.stderr.strip().splitlines()) == 1 and "Traceback" not in second.stderr
    assert second.stdout == ""


# ---------------------------------------------------------------------------- bad input
# A valid grid; each case below replaces one numbered line (or appends lines) to break it.
BASE_LINES = [
    "name: bad",                                                  # 1
    "env: {size: 8, n_agents: 2, n_mines: 3, max_steps: 20}",     # 2
    "algo:",                                                      # 3
    "  learning_starts: 200",                                     # 4
    "train: {trials: 40, interval: 20, n_worlds: 2}",             # 5
    "variants:",                                                  # 6
    "  pcdqn: {}",                                                # 7
    "  d3qn_per: {env: {pheromone: false}}",                      # 8
    "grid:",                                                      # 9
    "  variant: [pcdqn, d3qn_per]",                               # 10
    "  seed: [0, 1]",                                             # 11
]


def _grid(replace: dict[int, str] | None = None, append: tuple[str, ...] = ()) -> str:
    lines = list(BASE_LINES)
    for number, text in (replace or {}).items():
        lines[number - 1] = text
    return "\n".join([*lines, *append]) + "\n"


VALID = _grid()
# id: (command line, files to write in the working folder, strings the error line must hold, argparse usage?)
BAD_INPUT: dict[str, tuple[list[str], dict[str, str], list[str], bool]] = {
    "unknown_top_level_key": (["grid", "bad.yaml", "--out", "out"], {"bad.yaml": _grid(append=("colour: red",))},
                              ["bad.yaml:12:", "colour", "unknown key"], False),
    "unknown_env_knob": (["grid", "bad.yaml", "--out", "out"],
                         {"bad.yaml": _grid({2: "env: {size: 8, n_agents: 2, n_mines: 3, colour: red}"})},
                         ["bad.yaml:2:", "env.colour", "unknown env knob"], False),
    "unknown_algo_key": (["grid", "bad.yaml", "--out", "out"], {"bad.yaml": _grid({4: "  learning_rat: 0.001"})},
                         ["bad.yaml:4:", "algo.learning_rat", "unknown algo key"], False),
    "wrong_type": (["grid", "bad.yaml", "--out", "out"], {"bad.yaml": _grid({4: "  learning_rate: fast"})},
                   ["bad.yaml:4:", "algo.learning_rate", "fast"], False),
    "wrong_type_in_train_verb": (["train", "bad.yaml", "--out", "out"],
                                 {"bad.yaml": _grid({4: "  learning_rate: fast"})},
                                 ["bad.yaml:4:", "algo.learning_rate", "fast"], False),
    "out_of_range": (["grid", "bad.yaml", "--out", "out"], {"bad.yaml": _grid({4: "  gamma: 1.5"})},
                     ["bad.yaml:4:", "algo.gamma", "1.5"], False),
    "empty_axis": (["grid", "bad.yaml", "--out", "out"], {"bad.yaml": _grid({11: "  seed: []"})},
                   ["bad.yaml:11:", "grid.seed"], False),
    "empty_file": (["grid", "bad.yaml", "--out", "out"], {"bad.yaml": ""}, ["bad.yaml", "empty"], False),
    "malformed_yaml": (["grid", "bad.yaml", "--out", "out"], {"bad.yaml": _grid({4: "  net_arch: [64, 64}"})},
                       ["bad.yaml:4:", "YAML"], False),
    "duplicate_key": (["grid", "bad.yaml", "--out", "out"],
                      {"bad.yaml": _grid({5: "train: {trials: 40, interval: 20, trials: 50}"})},
                      ["bad.yaml:5:", "train.trials", "duplicate"], False),
    "unknown_variant": (["grid", "bad.yaml", "--out", "out"], {"bad.yaml": _grid({10: "  variant: [pcdqn, dqn]"})},
                        ["bad.yaml:10:", "grid.variant", "'dqn'"], False),
    "unknown_learner": (["grid", "bad.yaml", "--out", "out"], {"bad.yaml": _grid({8: "  d3qn_per: {learner: ppo}"})},
                        ["bad.yaml:8:", "variants.d3qn_per.learner", "ppo"], False),
    "algo_key_not_for_variant_learner": (
        ["grid", "bad.yaml", "--out", "out"],
        {"bad.yaml": _grid({8: "  d3qn_per: {learner: sb3_dqn, algo: {dueling: false}}"})},
        ["bad.yaml:8:", "variants.d3qn_per.algo.dueling", "sb3_dqn"], False),
    "env_error_of_one_run": (["grid", "bad.yaml", "--out", "out"],
                             {"bad.yaml": _grid(append=("  env.n_agents: [2, 70]",))},
                             ["bad.yaml:12:", "grid.env.n_agents", "70"], False),
    "placement_error_of_one_run": (["grid", "bad.yaml", "--out", "out"],
                                   {"bad.yaml": _grid(append=("  env.n_agents: [2, 60]",))},
                                   ["bad.yaml:12:", "grid.env.n_agents", "n_agents=60", "min_start_distance"], False),
    "negative_seed": (["grid", "bad.yaml", "--out", "out"], {"bad.yaml": _grid({11: "  seed: [0, -1]"})},
                      ["bad.yaml:11:", "grid.seed", "-1"], False),
    "zero_trials": (["grid", "bad.yaml", "--out", "out"],
                    {"bad.yaml": _grid({5: "train: {trials: 0, interval: 20, n_worlds: 2}"})},
                    ["bad.yaml:5:", "train.trials", "0"], False),
    "bad_axis_name": (["grid", "bad.yaml", "--out", "out"], {"bad.yaml": _grid(append=("  foo.bar: [1, 2]",))},
                      ["bad.yaml:12:", "grid.foo.bar"], False),
    "missing_config": (["grid", "missing.yaml", "--out", "out"], {}, ["missing.yaml", "no such file"], False),
    "jobs_zero": (["grid", "bad.yaml", "--out", "out", "--jobs", "0"], {"bad.yaml": VALID}, ["--jobs", "'0'"], True),
    "jobs_not_a_number": (["grid", "bad.yaml", "--out", "out", "--jobs", "x"], {"bad.yaml": VALID},
                          ["--jobs", "'x'"], True),
    "evaluate_missing_zip": (["evaluate", "out/model.zip", "--csv", "out/eval.csv"], {}, ["out/model.zip"], False),
    "evaluate_not_a_zip": (["evaluate", "model.zip", "--csv", "out/eval.csv"], {"model.zip": VALID},
                           ["model.zip", "not a zip"], False),
    "train_unknown_variant": (["train", "bad.yaml", "--variant", "nope", "--out", "out"], {"bad.yaml": VALID},
                              ["--variant", "'nope'"], False),
    "report_empty_folder": (["report", "empty"], {"empty/": ""}, ["empty", "no finished runs"], False),
    "report_missing_folder": (["report", "out"], {}, ["out: no such folder"], False),
}


def _bad_input_run(case: str, root: Path) -> tuple[subprocess.CompletedProcess[str], dict, dict]:
    args, files, _, _ = BAD_INPUT[case]
    cwd = root / case
    cwd.mkdir()
    for name, text in files.items():
        if name.endswith("/"):
            (cwd / name).mkdir()
        else:
            (cwd / name).write_text(text)
    before = _snapshot(cwd)
    proc = run_cli(args, cwd)
    return proc, before, _snapshot(cwd)


@pytest.fixture(scope="module")
def bad_input_results(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """Every bad-input case, run up to four at a time (each one is a fresh process: ~2 s of imports)."""
    return run_cases(BAD_INPUT, _bad_input_run, tmp_path_factory.mktemp("bad_input"))


@pytest.mark.parametrize("case", list(BAD_INPUT))
def test_bad_input_exits_2_with_one_line_naming_the_problem(bad_input_results: dict[str, Any], case: str) -> None:
    args, _, expected, usage = BAD_INPUT[case]
    proc, before, after = bad_input_results[case]
    assert proc.returncode == 2, (proc.returncode, proc.stdout, proc.stderr)
    assert "Traceback" not in proc.stderr
    assert proc.stdout == ""
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    errors = [line for line in lines if f"sb3-pcdqn {args[0]}: error: " in line]
    assert len(errors) == 1, proc.stderr
    if usage:  # argparse: its usage synopsis, then the one error line
        assert lines[0].startswith("usage: ") and lines[-1] == errors[0]
        assert all(line.startswith(" ") for line in lines[1:-1])
    else:
        assert lines == errors, proc.stderr
    for text in expected:
        assert text in errors[0], (text, errors[0])
    assert after == before  # nothing written, nothing removed
    assert "out" not in after

