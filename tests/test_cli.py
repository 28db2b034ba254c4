"""The installed ``sb3-pcdqn`` command, run as a user would, in a temporary folder."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from cli_helpers import run_cli

from sb3_pcdqn.cli import run_random_demo
from sb3_pcdqn.envs.core import OUTCOMES


def _rates(stdout: str) -> dict[str, float]:
    found = dict(re.findall(r"^\s+(\w+)\s+([0-9.]+)%$", stdout, flags=re.M))
    return {k: float(v) / 100 for k, v in found.items()}


def test_demo_prints_four_rates_that_sum_to_one(tmp_path: Path) -> None:
    proc = run_cli(["demo", "--trials", "200", "--no-progress"], tmp_path)
    assert proc.returncode == 0, proc.stderr
    rates = _rates(proc.stdout)
    assert sorted(rates) == sorted(OUTCOMES)
    assert sum(rates.values()) == pytest.approx(1.0, abs=2e-4)
    assert list(tmp_path.iterdir()) == []  # the demo writes nothing


def test_demo_same_seed_same_rates(tmp_path: Path) -> None:
    first = run_cli(["demo", "--trials", "150", "--seed", "7", "--no-progress"], tmp_path)
    second = run_cli(["demo", "--trials", "150", "--seed", "7", "--no-progress"], tmp_path)
    assert first.stdout == second.stdout


def test_random_demo_function_counts_trials() -> None:
    rates = run_random_demo(trials=64, n_worlds=8, seed=1, progress=False)
    # each trial has 4 agents: every rate is a multiple of 1 / (64 * 4)
    for value in rates.values():
        assert abs(value * 256 - round(value * 256)) < 1e-9


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["demo", "--trials", "0"], "--trials"),
        (["demo", "--trials", "many"], "--trials"),
        (["demo", "--seed", "-1"], "--seed"),
        (["evaluate", "model.zip", "--seed", str(2**64)], "argument --seed: expected an integer in 0..2**63 - 1"),
        (["train", "--seed", str(2**32)], "argument --seed: expected an integer in 0..2**32 - 1"),
        (["demo", "--mines", "400"], "n_mines"),
        (["demo", "--size", "1"], "size"),
        (["nonsense"], "invalid choice"),
    ],
)
def test_bad_command_lines_exit_2_with_message(tmp_path: Path, args: list[str], message: str) -> None:
    proc = run_cli(args + ["--no-progress"] if args[0] == "demo" else args, tmp_path)
    assert proc.returncode == 2
    assert message in proc.stderr
    assert "Traceback" not in proc.stderr
    assert list(tmp_path.iterdir()) == []
