"""A new user's first commands, run as installed in a folder outside the repository: shipped grids by
name, ``python -m sb3_pcdqn``, a ``train`` that reports how the agents did and what to run next,
progress as plain lines when stderr is a file, ``--device`` and ``--tensorboard-log``."""

from __future__ import annotations

import json
import re
import shlex
import sys
from pathlib import Path

import pytest
from cli_helpers import run_cli

from sb3_pcdqn.envs.core import OUTCOMES

SHORT = "train: {trials: 20}\n"  # a fragment that shortens the smoke grid's runs


def _progress_lines(stderr: str, prefix: str) -> list[str]:
    return [line for line in stderr.splitlines() if line.startswith(prefix)]


def test_train_reports_the_last_interval_the_folder_and_what_to_try_next(tmp_path: Path) -> None:
    proc = run_cli(["train", "smoke", "--trials", "60", "--out", "run"], tmp_path)
    assert proc.returncode == 0, proc.stderr
    out = proc.stdout
    assert out.startswith("finished 60 trials, "), out
    assert out.splitlines()[0].endswith(": run"), out
    # the smoke grid reports every 20 trials: the last interval is trials 40-59
    assert "last 20 trials (40-59), share of agents:" in out, out
    rates = {k: float(v) / 100 for k, v in re.findall(r"^\s+(\w+)\s+([0-9.]+)%$", out, flags=re.M)}
    assert sorted(rates) == sorted(OUTCOMES) and sum(rates.values()) == pytest.approx(1.0, abs=1e-3)
    run_json = json.loads((tmp_path / "run" / "run.json").read_text())
    assert run_json["last_interval"]["first"] == 40 and run_json["last_interval"]["last"] == 59
    for name, value in run_json["last_interval"]["rates"].items():
        assert rates[name] == pytest.approx(value, abs=5e-5)
    trials = (tmp_path / "run" / "trials.csv").read_text().splitlines()[1:]
    arrived = sum(int(row.split(",")[3]) for row in trials[40:60])
    assert rates["arrived"] == pytest.approx(arrived / (20 * 2), abs=5e-5)  # 2 agents a trial

    # while it trained: plain lines with the running success rate, no carriage-return frames
    lines = _progress_lines(proc.stderr, "train pcdqn__seed=0: ")
    assert "\r" not in proc.stderr
    assert 1 <= len(lines) <= 11 and all("success " in line for line in lines), proc.stderr
    assert lines[-1].startswith("train pcdqn__seed=0: 60/60 trials (100%)"), proc.stderr

    # the command it suggests works as printed
    (suggested,) = [line.removeprefix("next: ") for line in out.splitlines() if line.startswith("next: ")]
    assert suggested == "sb3-pcdqn evaluate run/model.zip --trials 100 --seed 0"
    args = shlex.split(suggested)[1:]
    evaluated = run_cli(args, tmp_path)
    assert evaluated.returncode == 0, evaluated.stderr
    assert "100 greedy trials" in evaluated.stdout


def test_shipped_grids_by_name_from_any_folder(tmp_path: Path) -> None:
    (tmp_path / "short.yaml").write_text(SHORT)
    by_name = run_cli(["grid", "smoke", "--override", "short.yaml", "--out", "a"], tmp_path)
    assert by_name.returncode == 0, by_name.stderr
    by_path = run_cli(["grid", "grids/smoke.yaml", "--override", "short.yaml", "--out", "b", "--jobs", "2"], tmp_path,
                   cli=[sys.executable, "-m", "sb3_pcdqn"])
    assert by_path.returncode == 0, by_path.stderr
    runs = sorted(p.name for p in (tmp_path / "a" / "runs").iterdir())
    assert len(runs) == 4
    for run in runs:
        assert (tmp_path / "a" / "runs" / run / "trials.csv").read_bytes() == \
            (tmp_path / "b" / "runs" / run / "trials.csv").read_bytes()
    for proc, folder in ((by_name, "a"), (by_path, "b")):
        lines = _progress_lines(proc.stderr, f"grid {folder}: ")
        assert "\r" not in proc.stderr and len(lines) == 4, proc.stderr  # 4 runs: each one a tenth or more
        assert lines[-1].startswith(f"grid {folder}: 4/4 runs (100%)"), proc.stderr
        assert re.search(r"last: \S+__seed=\d success \d+\.\d%$", lines[-1]), lines[-1]


def test_an_unknown_grid_name_lists_the_shipped_ones(tmp_path: Path) -> None:
    proc = run_cli(["grid", "smok"], tmp_path)
    assert proc.returncode == 2
    (line,) = proc.stderr.splitlines()
    assert line.startswith("sb3-pcdqn grid: error: smok: no such file, and not the name of a shipped grid (")
    assert "smoke" in line and "paper" in line
    assert list(tmp_path.iterdir()) == []


def test_device_and_tensorboard_log(tmp_path: Path) -> None:
    proc = run_cli(["train", "smoke", "--trials", "20", "--out", "run", "--device", "cpu", "--tensorboard-log", "tb",
                 "--no-progress"], tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert json.loads((tmp_path / "run" / "run.json").read_text())["device"] == "cpu"
    events = list((tmp_path / "tb").glob("pcdqn__seed=0_1/events.out.tfevents.*"))
    assert len(events) == 1 and events[0].stat().st_size > 0
    assert proc.stderr.splitlines() == ["training pcdqn (pcdqn__seed=0) for 20 trials -> run"]  # no progress


@pytest.mark.parametrize("device", ["nonsense", "cuda:0"])
def test_a_device_that_cannot_be_used_is_one_line(tmp_path: Path, device: str) -> None:
    import torch

    if device.startswith("cuda") and torch.cuda.is_available():
        pytest.skip("this machine has CUDA")
    proc = run_cli(["grid", "smoke", "--device", device], tmp_path)
    assert proc.returncode == 2
    (line,) = proc.stderr.splitlines()
    assert line.startswith(f"sb3-pcdqn grid: error: --device {device}"), line
    assert list(tmp_path.iterdir()) == []
