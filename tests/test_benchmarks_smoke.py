"""Smoke tests of the benchmark CLI: each benchmark runs (tiny options) and ends with its JSON line."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
RATES = ("agent_steps_per_s", "active_agent_steps_per_s", "supersuit_agent_steps_per_s", "vs_supersuit")


def _benchmarks(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "benchmarks", *args], cwd=ROOT, capture_output=True, text=True, timeout=60
    )


def test_env_benchmark_ends_with_one_json_line() -> None:
    proc = _benchmarks("env", "--seconds", "0.2", "--repeats", "1")
    assert proc.returncode == 0, proc.stderr
    result = json.loads(proc.stdout.strip().splitlines()[-1])
    for key in RATES:
        assert isinstance(result[key], float) and result[key] > 0, key
    assert result["vs_supersuit"] == pytest.approx(result["agent_steps_per_s"] / result["supersuit_agent_steps_per_s"])
    assert result["active_agent_steps_per_s"] <= result["agent_steps_per_s"]
    assert {"python", "numpy", "cpu_count"} <= set(result["machine"])


def _last_json(proc: subprocess.CompletedProcess[str]) -> dict:
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout.strip().splitlines()[-1])


def test_per_benchmark_ends_with_one_json_line() -> None:
    proc = _benchmarks("per", "--capacity", "10000", "--repeats", "1", "--seconds", "0.2")
    result = _last_json(proc)
    assert result["benchmark"] == "per"
    for key in ("ours_us", "cpprb_us", "vs_cpprb"):
        assert isinstance(result[key], float) and result[key] > 0, key
    assert result["vs_cpprb"] == pytest.approx(result["ours_us"] / result["cpprb_us"])
    assert (result["capacity"], result["batch_size"]) == (10_000, 256)
    assert [(c["capacity"], c["batch"]) for c in result["cases"]] == [(10_000, 32), (10_000, 256)]
    assert [a["capacity"] for a in result["add_cases"]] == [10_000]
    assert all(a["ours_add_us"] > 0 and a["cpprb_add_us"] > 0 for a in result["add_cases"])
    assert {"python", "numpy", "cpu_count"} <= set(result["machine"])


def test_train_benchmark_ends_with_one_json_line() -> None:
    proc = _benchmarks("train", "--timesteps", "2000", "--repeats", "1")
    result = _last_json(proc)
    assert result["benchmark"] == "train"
    for key in ("pcdqn_steps_per_s", "sb3_dqn_steps_per_s", "vs_sb3_dqn"):
        assert isinstance(result[key], float) and result[key] > 0, key
    assert result["vs_sb3_dqn"] == pytest.approx(result["pcdqn_steps_per_s"] / result["sb3_dqn_steps_per_s"])
    assert (result["n_worlds"], result["n_agents"], result["torch_threads"]) == (1, 4, 1)
    assert [c["slots"] for c in result["cases"]] == [4, 256]
    for case in result["cases"]:  # past learning_starts: both trained, equally often
        assert case["pcdqn_updates"] == case["sb3_dqn_updates"] > 0
    assert result["settings"]["learning_starts"] < result["timesteps"]


def test_unknown_benchmark_exits_2_naming_the_known_ones() -> None:
    proc = _benchmarks("no-such-benchmark")
    assert proc.returncode == 2
    assert proc.stdout == ""
    assert len(proc.stderr.strip().splitlines()) == 1 and "env" in proc.stderr
