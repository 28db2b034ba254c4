"""Smoke tests of the benchmark CLI: each benchmark runs (tiny options) and ends with its JSON line."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
BENCHMARK_ORDER = ("env", "per", "train", "memory", "scaling")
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
    assert (result["capacity"], result["batch_size"]) == (10_000, 64)
    assert [(c["capacity"], c["batch"]) for c in result["cases"]] == [(10_000, b) for b in (32, 64, 128, 256)]
    assert [a["capacity"] for a in result["add_cases"]] == [10_000]
    training = [c for c in result["cases"] if c["batch"] in (32, 64, 128)]
    worst = max(training, key=lambda c: c["vs_cpprb"])
    assert (result["worst_capacity"], result["worst_batch"]) == (worst["capacity"], worst["batch"])
    assert result["worst_vs_cpprb"] == worst["vs_cpprb"] and result["worst_batches"] == [32, 64, 128]
    floor = result["floor"]
    assert (floor["capacity"], floor["batch"]) == (100, 1) and floor["ours_us"] > 0 and floor["cpprb_us"] > 0
    assert floor["vs_cpprb"] == pytest.approx(floor["ours_us"] / floor["cpprb_us"])
    assert all(a["ours_add_us"] > 0 and a["cpprb_add_us"] > 0 for a in result["add_cases"])
    assert {"python", "numpy", "cpu_count"} <= set(result["machine"])


def test_train_benchmark_ends_with_one_json_line() -> None:
    proc = _benchmarks("train", "--timesteps", "2000", "--repeats", "1", "--pack-trials", "5")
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
    packed = result["packed"]
    assert result["packed_vs_single"] == pytest.approx(packed["packed_steps_per_s"] / packed["single_steps_per_s"])
    assert packed["seeds"] == 10 and packed["packed_timesteps"] > packed["single_timesteps"] > 0
    parts = result["breakdown"]
    assert parts["step"] > 0 and all(parts[name] > 0 for name in ("sample", "forward", "backward", "env"))
    measured = sum(v for k, v in parts.items() if k not in ("step", "other"))
    assert parts["other"] == pytest.approx(parts["step"] - measured)


def test_scaling_benchmark_covers_worlds_agents_and_field_size() -> None:
    result = _last_json(_benchmarks("scaling", "--seconds", "0.1", "--repeats", "1"))
    assert result["benchmark"] == "scaling"
    axes: dict[str, list[dict]] = {}
    for case in result["cases"]:
        axes.setdefault(case["axis"], []).append(case)
        assert case["slots"] == case["worlds"] * case["agents"]
        assert case["us_per_step"] == pytest.approx(case["us_per_agent_step"] * case["slots"])
        assert case["us_per_agent_step"] == pytest.approx(1e6 / case["agent_steps_per_s"])
        assert 0 < case["active_share"] <= 1
        assert case["us_per_active_agent_step"] == pytest.approx(case["us_per_agent_step"] / case["active_share"])
    assert [c["worlds"] for c in axes["worlds"]] == [1, 16, 64, 256]
    assert [(c["agents"], c["slots"]) for c in axes["agents"]] == [(4, 1024), (16, 1024), (64, 1024)]
    assert [(c["size"], c["mines"], c["max_steps"]) for c in axes["field"]] == [
        (16, 15, 30),
        (32, 60, 120 // 2),
        (64, 240, 120),
    ]
    assert axes["agents"][0] == {**axes["field"][0], "axis": "agents"}  # the shared case is measured once
    ratios = result["agent_step_cost_ratios"]
    assert ratios["worlds_1_vs_256"] == pytest.approx(
        axes["worlds"][0]["us_per_agent_step"] / axes["worlds"][-1]["us_per_agent_step"]
    )
    assert all(math.isfinite(v) and v > 0 for v in ratios.values())


def _check_memory_rows(result: dict, capacity: int) -> None:
    """Sanity of the memory benchmark's figures: real bytes at least the raw bytes, finite ratios."""
    rows = {row["buffer"]: row for row in result["buffers"]}
    obs_dim = result["obs_shape"][0]
    assert result["raw_row_bytes"] == 2 * obs_dim * 4 + 1 + 4 + 1
    for name, row in rows.items():
        assert row["capacity"] == capacity
        tree = (2 * capacity - 1) * 8 if name in ("ours", "cpprb") else 0
        assert row["raw_bytes"] == capacity * result["raw_row_bytes"] + tree, name
        assert row["rss_bytes"] is not None and row["rss_bytes"] > 0.5 * row["raw_bytes"], name
        assert math.isfinite(row["rss_vs_raw"]) and row["rss_vs_raw"] == pytest.approx(
            row["rss_bytes"] / row["raw_bytes"]
        )
    ours = rows["ours"]
    # every stored field at least as wide as its raw need, plus the tree: above raw, but not wildly
    assert ours["raw_bytes"] <= ours["nbytes"] < 2 * ours["raw_bytes"]
    assert result["nbytes_vs_raw"] == pytest.approx(ours["nbytes"] / ours["raw_bytes"]) and result["nbytes_vs_raw"] >= 1
    fields = {f["field"]: f["nbytes"] for f in ours["fields"]}
    assert fields["observations"] == fields["next_observations"] == capacity * obs_dim * 4
    assert fields["tree.nodes"] >= (2 * capacity - 1) * 8
    assert ours["nbytes"] == sum(fields.values())


def test_memory_benchmark_measures_every_buffer_against_raw_bytes() -> None:
    proc = _benchmarks("memory", "--capacity", "20000", "--same-process")
    result = _last_json(proc)
    assert result["benchmark"] == "memory"
    assert (result["capacity"], result["isolation"], result["n_actions"]) == (20_000, "same-process", 8)
    assert result["obs_shape"] == [34]  # the paper task: 4 agents on 16x16 with 15 mines
    assert [row["buffer"] for row in result["buffers"]] == ["ours", "cpprb", "sb3"] and result["skipped"] == []
    assert result["buffers"][1]["nbytes"] is None  # cpprb: resident set only
    assert result["buffers"][2]["nbytes"] >= result["buffers"][2]["raw_bytes"]
    _check_memory_rows(result, 20_000)


def test_memory_benchmark_in_fresh_processes() -> None:
    proc = _benchmarks("memory", "--capacity", "20000", "--buffers", "ours", "sb3")
    result = _last_json(proc)
    assert result["isolation"] == "subprocess"
    assert [row["buffer"] for row in result["buffers"]] == ["ours", "sb3"]
    _check_memory_rows(result, 20_000)


def test_memory_benchmark_refuses_a_buffer_over_the_limit_in_one_line() -> None:
    proc = _benchmarks("memory", "--capacity", "20000", "--max-gib", "0.001")
    assert proc.returncode == 1 and proc.stdout == ""
    assert len(proc.stderr.strip().splitlines()) == 1 and "--max-gib" in proc.stderr


def test_all_quick_writes_the_report_and_its_json(tmp_path: Path) -> None:
    out = tmp_path / "nested" / "benchmarks.md"
    proc = subprocess.run(
        [sys.executable, "-m", "benchmarks", "all", "--quick", "--out", str(out)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=180,
    )
    summary = _last_json(proc)
    assert summary["benchmark"] == "all" and summary["quick"] is True
    assert summary["out"] == str(out) and [r["benchmark"] for r in summary["runs"]] == list(BENCHMARK_ORDER)
    assert all(r["returncode"] == 0 for r in summary["runs"])
    assert sorted(p.name for p in out.parent.iterdir()) == ["benchmarks.json", "benchmarks.md"]  # no temp files left

    document = json.loads(out.with_suffix(".json").read_text())
    results = {r["benchmark"]: r for r in document["results"]}
    assert list(results) == list(BENCHMARK_ORDER)
    assert document["quick"] is True and document["command"] == f"python -m benchmarks all --quick --out {out}"
    assert {"cpu_count", "python", "numpy"} <= set(document["machine"])
    statuses = {f"{t['benchmark']}.{t['key']}": t["status"] for t in document["targets"]}
    assert statuses == summary["targets"]
    assert set(statuses) == {"env.agent_steps_per_s", "env.vs_supersuit", "per.vs_cpprb", "per.worst_vs_cpprb",
                             "train.vs_sb3_dqn", "train.packed_vs_single"}
    assert statuses["per.vs_cpprb"] == "n/a"  # quick: 10,000 rows, the target is for 1,000,000
    assert all(s in ("met", "missed") for k, s in statuses.items() if k != "per.vs_cpprb")
    assert results["env"]["vs_supersuit"] > 1 and results["memory"]["nbytes_vs_raw"] >= 1
    assert {c["axis"] for c in results["scaling"]["cases"]} == {"worlds", "agents", "field"}

    report = out.read_text()
    assert report.startswith("# Benchmarks\n")
    assert f"`python -m benchmarks all --quick --out {out}`" in report and "Quick run" in report
    for heading in (
        "## Headlines",
        "## Environment throughput against SuperSuit",
        "## Prioritized replay against cpprb",
        "## Training throughput against SB3's DQN",
        "## Replay memory against raw bytes",
        "## Scaling: worlds, agents, field size, replay capacity",
    ):
        assert heading in report, heading
    for row in ("| ours | 256 | 4 | 1,024 | on | arrival |", "| supersuit | 16 |", "| 10,000 | 256 |", "| sb3 |"):
        assert row in report, row
    missed = [k for k, s in statuses.items() if s == "missed"]
    assert ("### Targets missed" in report) == bool(missed)


def test_every_registered_benchmark_declares_itself_and_imports_light() -> None:
    """``all`` runs the registry in the declared order; importing a module for its declaration loads no torch."""
    code = (
        "import importlib, json, sys\n"
        "from benchmarks.__main__ import BENCHMARKS\n"
        "from benchmarks._common import Declaration\n"
        "declared = {n: importlib.import_module(m).DECLARATION for n, m in BENCHMARKS.items()}\n"
        "assert all(isinstance(d, Declaration) for d in declared.values())\n"
        "heavy = sorted(m for m in ('torch', 'stable_baselines3', 'supersuit', 'sb3_pcdqn') if m in sys.modules)\n"
        "print(json.dumps({'heavy': heavy, 'order': {n: d.order for n, d in declared.items()}}))\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=60)
    found = _last_json(proc)
    assert found["heavy"] == []
    assert sorted(found["order"], key=found["order"].get) == list(BENCHMARK_ORDER)

    from benchmarks import report

    declared = report.declarations()
    assert list(declared) == list(BENCHMARK_ORDER)
    assert [(name, t.key) for name, t in report.targets(declared)] == [
        ("env", "agent_steps_per_s"),
        ("env", "vs_supersuit"),
        ("per", "vs_cpprb"),
        ("per", "worst_vs_cpprb"),
        ("train", "vs_sb3_dqn"),
        ("train", "packed_vs_single"),
    ]


def test_report_names_a_failed_benchmark_and_its_targets() -> None:
    """A benchmark that did not finish: its targets are ``failed``, its section says so, the others render."""
    from benchmarks import report

    declared = report.declarations()
    per = {"ours_us": 30.0, "cpprb_us": 20.0, "vs_cpprb": 1.5, "capacity": 1_000_000, "batch_size": 64}
    per_cases = [{"capacity": 1_000_000, "batch": 64, "ours_us": 30.0, "cpprb_us": 20.0, "vs_cpprb": 1.5}]
    outcomes = {
        "env": report.Outcome("env", [], returncode=1, stderr_tail="RuntimeError: boom"),
        "per": report.Outcome(
            "per",
            [],
            result={
                **per,
                "alpha": 0.6,
                "beta": 0.4,
                "seconds": 1.0,
                "repeats": 3,
                "cases": per_cases,
                "add_cases": [],
                "worst_vs_cpprb": 1.5,
                "worst_capacity": 1_000_000,
                "worst_batch": 64,
                "worst_batches": [32, 64, 128],
                "floor": {"capacity": 100, "batch": 1, "ours_us": 9.0, "cpprb_us": 6.0, "vs_cpprb": 1.5},
            },
        ),
    }
    verdicts = report.judge(outcomes, declared)
    assert [(v["benchmark"], v["status"]) for v in verdicts] == [
        ("env", "failed"),
        ("env", "failed"),
        ("per", "missed"),
        ("per", "missed"),
        ("train", "failed"),
        ("train", "failed"),
    ]
    machine = {"processor": "x86_64", "cpu_count": 2, "platform": "Linux", "python": "3", "numpy": "2"}
    meta = {
        "command": "c",
        "date": "d",
        "commit": "e",
        "wall_s": 1.0,
        "quick": False,
        "json": "r.json",
        "readme_link": "README.md",
        "machine": {**machine, "load_average": [2.0, 1.0, 0.5]},
    }
    text = report.render(outcomes, meta, verdicts, declared)
    assert "- **env did not finish** (exit 1): RuntimeError: boom" in text
    assert "## Environment throughput against SuperSuit" in text and "Did not finish: exit 1" in text
    assert (
        "**per: time of sample(64) + update_priorities against cpprb, 1,000,000 rows is 1.50x, target at most"
        " 1.00x.** Ours takes 30 us, cpprb 20 us." in text
    )
    assert "Load average when the run began: 2.00." in text


def test_unknown_benchmark_exits_2_naming_the_known_ones() -> None:
    proc = _benchmarks("no-such-benchmark")
    assert proc.returncode == 2
    assert proc.stdout == ""
    assert len(proc.stderr.strip().splitlines()) == 1
    assert all(name in proc.stderr for name in (*BENCHMARK_ORDER, "all"))
