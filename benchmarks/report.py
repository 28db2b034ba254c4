"""Run every benchmark, each in a fresh process, and write one Markdown report with its JSON beside it.

``python -m benchmarks all [--quick] [--out reports/benchmarks.md]`` runs every benchmark of
``BENCHMARKS`` (``benchmarks/__main__.py``) one after the other, in the order their modules declare,
each as ``python -m benchmarks NAME`` in its own process (so no benchmark inherits another's heap,
torch state or warm caches), echoes their tables, reads each one's last stdout line (its JSON), and
writes:

- ``--out`` (Markdown): the command, date, git commit, machine, the headline figures against their
  targets, a note for every target missed, and each benchmark's tables;
- the same path with suffix ``.json``: the command, date, commit, machine and every benchmark's JSON.

Both are written atomically (``sb3_pcdqn.experiments.folders.files.write_atomic``: a temporary file in the
same folder, then a rename). ``--quick`` runs every benchmark with its declared quick options, tiny
timings and budgets (seconds in all): for testing the report, not for its figures.

Everything the report knows of a benchmark comes from its module's ``DECLARATION``
(:class:`benchmarks._common.Declaration`): its order, its quick options, its targets and its section.
"""

from __future__ import annotations

import argparse
import datetime
import importlib
import json
import os
import platform
import shlex
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from benchmarks.__main__ import BENCHMARKS
from benchmarks._common import Declaration, Target, machine_info, markdown_table
from sb3_pcdqn.experiments.folders.files import write_atomic

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_OUT = "reports/benchmarks.md"


def declarations() -> dict[str, Declaration]:
    """Every registered benchmark's ``DECLARATION``, by name, in their declared order (ties: registry order)."""
    found: dict[str, Declaration] = {}
    for name, module_name in BENCHMARKS.items():
        declaration = getattr(importlib.import_module(module_name), "DECLARATION", None)
        if not isinstance(declaration, Declaration):
            raise TypeError(f"benchmark {name!r} ({module_name}) has no DECLARATION of type Declaration")
        found[name] = declaration
    return dict(sorted(found.items(), key=lambda item: item[1].order))


@dataclass
class Outcome:
    """One benchmark's run: its command, wall time, exit status, echoed stdout and parsed JSON."""

    name: str
    args: list[str]
    wall_s: float = 0.0
    returncode: int = 0
    stdout: list[str] = field(default_factory=list)  # every line but the JSON one
    stderr_tail: str = ""
    result: dict[str, Any] | None = None

    @property
    def command(self) -> str:
        return shlex.join(["python", "-m", "benchmarks", self.name, *self.args])


def run_benchmark(name: str, args: list[str]) -> Outcome:
    """Run ``python -m benchmarks NAME ARGS`` in a fresh process, echoing its stdout as it comes."""
    out = Outcome(name, args)
    print(f"== {out.command}", flush=True)
    start = time.perf_counter()
    with tempfile.TemporaryFile(mode="w+", encoding="utf-8") as err:
        proc = subprocess.Popen(
            [sys.executable, "-m", "benchmarks", name, *args],
            cwd=ROOT,
            stdout=subprocess.PIPE,
            stderr=err,
            text=True,
            bufsize=1,
        )
        assert proc.stdout is not None
        lines = []
        for line in proc.stdout:
            line = line.rstrip("\n")
            lines.append(line)
            if not line.startswith("{"):
                print(line, flush=True)
        out.returncode = proc.wait()
        err.seek(0)
        stderr = err.read()
    out.wall_s = time.perf_counter() - start
    if stderr:
        sys.stderr.write(stderr)
    if out.returncode == 0 and lines:
        try:
            out.result = json.loads(lines[-1])
        except json.JSONDecodeError:
            out.returncode = -1
            out.stderr_tail = "its last stdout line is not JSON"
        else:
            lines = lines[:-1]
    elif out.returncode == 0:
        out.returncode, out.stderr_tail = -1, "it printed nothing"
    if out.returncode != 0 and not out.stderr_tail:
        out.stderr_tail = (stderr.strip().splitlines() or ["(no stderr)"])[-1]
    out.stdout = lines
    print(f"== {name}: {'exit ' + str(out.returncode) if out.returncode else 'done'} in {out.wall_s:.1f} s", flush=True)
    return out


# --------------------------------------------------------------------------------------- provenance
def git_commit() -> str:
    """``git rev-parse --short HEAD`` of the repository (noting uncommitted changes to tracked files)."""
    try:
        head = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True, timeout=10, check=True
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"],
            cwd=ROOT,
            capture_output=True,
            text=True,
            timeout=30,
            check=True,
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return f"{head} (with uncommitted changes to tracked files)" if dirty else head


def _proc_field(path: str, key: str) -> str | None:
    try:
        with open(path, encoding="utf-8") as f:
            for line in f:
                name, _, value = line.partition(":")
                if name.strip() == key:
                    return value.strip()
    except OSError:
        pass
    return None


def host_info() -> dict[str, Any]:
    """machine_info() plus the CPU model, total memory and the load average (where the OS tells)."""
    info = machine_info()
    info["cpu_model"] = _proc_field("/proc/cpuinfo", "model name") or platform.processor() or None
    total = _proc_field("/proc/meminfo", "MemTotal")
    info["memory_gib"] = round(int(total.split()[0]) / (1 << 20), 1) if total else None
    info["load_average"] = list(os.getloadavg()) if hasattr(os, "getloadavg") else None
    return info


# ---------------------------------------------------------------------------------------- targets
def targets(declared: dict[str, Declaration]) -> list[tuple[str, Target]]:
    """Every declared target with its benchmark's name, in the report's order."""
    return [(name, t) for name, d in declared.items() for t in d.targets]


def miss_note(benchmark: str, target: Target, result: dict[str, Any], load: list[float] | None) -> str:
    """One honest sentence or two on a missed target: the figures behind it and the known cost."""
    note = f"**{benchmark}: {target.figure} is {target.value(result)}, target {target.target()}.**"
    why = target.explain(result)
    if why:
        note += " " + why
    if target.load_note and load:
        note += f" Load average when the run began: {load[0]:.2f}."
    return note


def judge(outcomes: dict[str, Outcome], declared: dict[str, Declaration]) -> list[dict[str, Any]]:
    """Every target's row: benchmark, figure, value, target and status (met, missed, n/a, failed)."""
    rows = []
    for name, t in targets(declared):
        result = outcomes[name].result if name in outcomes else None
        if result is None:
            rows.append(
                {
                    "benchmark": name,
                    "figure": t.figure,
                    "key": t.key,
                    "value": None,
                    "target": t.target(),
                    "status": "failed",
                    "reason": "the benchmark did not finish",
                }
            )
            continue
        reason = t.applies(result)
        status = "n/a" if reason else ("met" if t.met(result) else "missed")
        rows.append(
            {
                "benchmark": name,
                "figure": t.figure,
                "key": t.key,
                "value": result[t.key],
                "shown": t.value(result),
                "target": t.target(),
                "status": status,
                "reason": reason,
            }
        )
    return rows


def render(
    outcomes: dict[str, Outcome], meta: dict[str, Any], verdicts: list[dict[str, Any]], declared: dict[str, Declaration]
) -> str:
    """The Markdown report."""
    m = meta["machine"]
    load = m.get("load_average")
    lines = [
        "# Benchmarks",
        "",
        f"Written by `{meta['command']}` on {meta['date']} at commit `{meta['commit']}`, in "
        f"{meta['wall_s']:.0f} s. Each benchmark ran as `python -m benchmarks NAME` in a fresh single-threaded "
        "process, one after the other; how each one measures is in "
        f"[benchmarks/README.md]({meta['readme_link']}). Raw results: "
        f"[{Path(meta['json']).name}]({Path(meta['json']).name}).",
        "",
        f"Machine: {m.get('cpu_model') or m['processor']}, {m['cpu_count']} CPUs, "
        + (f"{m['memory_gib']} GiB memory, " if m.get("memory_gib") else "")
        + f"{m['platform']}; Python {m['python']}, numpy {m['numpy']}"
        + (
            f"; load average {load[0]:.2f} / {load[1]:.2f} / {load[2]:.2f} (1 / 5 / 15 min) when the run began."
            if load
            else "."
        ),
    ]
    if meta["quick"]:
        lines += [
            "",
            "> **Quick run (`--quick`)**: every timing is a fraction of a second and every budget tiny, "
            "to test the report. These figures are not the package's performance.",
        ]
    lines += ["", "## Headlines", ""]
    lines.append(
        markdown_table(
            [
                {
                    "benchmark": v["benchmark"],
                    "figure": v["figure"],
                    "measured": v.get("shown", "-"),
                    "target": v["target"],
                    "status": v["status"] if not v.get("reason") else f"{v['status']} ({v['reason']})",
                }
                for v in verdicts
            ]
        )
    )
    results = {name: o.result for name, o in outcomes.items() if o.result is not None}
    for name, result in results.items():
        headline = declared[name].headline(result)
        if headline is not None:
            lines += ["", headline]
    notes = [
        miss_note(name, t, outcomes[name].result or {}, load)
        for (name, t), v in zip(targets(declared), verdicts)
        if v["status"] == "missed"
    ]
    failed = [o for o in outcomes.values() if o.result is None]
    if notes or failed:
        lines += ["", "### Targets missed", ""]
        lines += [f"- {n}" for n in notes]
        lines += [f"- **{o.name} did not finish** (exit {o.returncode}): {o.stderr_tail}" for o in failed]
    for name, outcome in outcomes.items():
        lines += ["", f"## {declared[name].title}", "", f"`{outcome.command}` ({outcome.wall_s:.0f} s)", ""]
        if outcome.result is None:
            lines.append(f"Did not finish: exit {outcome.returncode}, {outcome.stderr_tail}")
            continue
        lines += declared[name].section(outcome.result, results)
        if outcome.stdout:
            lines += ["", "<details><summary>stdout</summary>", "", "```", *outcome.stdout, "```", "", "</details>"]
    return "\n".join(lines) + "\n"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``python -m benchmarks all``: ``--quick`` and ``--out``."""
    parser.add_argument("--quick", action="store_true", help="tiny timings and budgets (tests the report, seconds)")
    parser.add_argument(
        "--out",
        default=DEFAULT_OUT,
        help="the Markdown report; its JSON goes beside it with suffix .json (default %(default)s)",
    )


def run(args: argparse.Namespace) -> dict[str, Any]:
    """Run every benchmark, write the report and its JSON, return the summary."""
    out = Path(args.out)
    if out.suffix == ".json":
        raise SystemExit("--out is the Markdown report; its JSON is written beside it with suffix .json")
    json_path = out.with_suffix(".json")
    command = "python -m benchmarks all" + (" --quick" if args.quick else "")
    command += "" if args.out == DEFAULT_OUT else f" --out {shlex.quote(args.out)}"
    machine = host_info()
    date = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M:%S UTC")
    commit = git_commit()
    declared = declarations()
    start = time.perf_counter()
    outcomes = {name: run_benchmark(name, list(d.quick_args) if args.quick else []) for name, d in declared.items()}
    wall = time.perf_counter() - start
    verdicts = judge(outcomes, declared)
    meta = {
        "command": command,
        "date": date,
        "commit": commit,
        "quick": bool(args.quick),
        "wall_s": wall,
        "machine": machine,
        "json": str(json_path),
        "readme_link": Path(os.path.relpath(ROOT / "benchmarks" / "README.md", out.resolve().parent)).as_posix(),
    }
    document = {
        **{k: v for k, v in meta.items() if k not in ("json", "readme_link")},
        "targets": verdicts,
        "runs": [
            {"benchmark": o.name, "command": o.command, "wall_s": o.wall_s, "returncode": o.returncode}
            for o in outcomes.values()
        ],
        "results": [o.result for o in outcomes.values() if o.result is not None],
    }
    out.parent.mkdir(parents=True, exist_ok=True)
    write_atomic(json_path, json.dumps(document, indent=1) + "\n")
    write_atomic(out, render(outcomes, meta, verdicts, declared))
    failed = [o.name for o in outcomes.values() if o.result is None]
    print(f"wrote {out} and {json_path} in {wall:.0f} s")
    for v in verdicts:
        print(f"  {v['benchmark']}: {v['figure']}: {v.get('shown', '-')} (target {v['target']}): {v['status']}")
    if failed:
        raise SystemExit(f"benchmarks that did not finish: {', '.join(failed)} (see {out})")
    return {
        "out": str(out),
        "json": str(json_path),
        "quick": bool(args.quick),
        "commit": commit,
        "wall_s": wall,
        "targets": {f"{v['benchmark']}.{v['key']}": v["status"] for v in verdicts},
        "runs": document["runs"],
    }
