"""Smoke test of the benchmark CLI: ``python -m benchmarks env`` runs and ends with its JSON line."""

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


def test_unknown_benchmark_exits_2_naming_the_known_ones() -> None:
    proc = _benchmarks("no-such-benchmark")
    assert proc.returncode == 2
    assert proc.stdout == ""
    assert len(proc.stderr.strip().splitlines()) == 1 and "env" in proc.stderr
