"""Run every benchmark, each in a fresh process, and write one Markdown report with its JSON beside it.

``python -m benchmarks all [--quick] [--out reports/benchmarks.md]`` runs ``env``, ``per``, ``train``,
``memory`` and ``scaling`` one after the other, each as ``python -m benchmarks NAME`` in its own
process (so no benchmark inherits another's heap, torch state or warm caches), echoes their tables,
reads each one's last stdout line (its JSON), and writes:

- ``--out`` (Markdown): the command, date, git commit, machine, the headline figures against their
  targets, a note for every target missed, and each benchmark's tables;
- the same path with suffix ``.json``: the command, date, commit, machine and every benchmark's JSON.

Both are written atomically (a temporary file in the same folder, then ``os.replace``). ``--quick``
runs every benchmark with tiny timings and budgets (seconds in all): for testing the report, not for
its figures.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import shlex
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from benchmarks._common import machine_info, markdown_table

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_OUT = "reports/benchmarks.md"
ORDER = ("env", "per", "train", "memory", "scaling")
QUICK_ARGS: dict[str, list[str]] = {
    "env": ["--seconds", "0.05", "--repeats", "1"],
    "per": ["--capacity", "10000", "--seconds", "0.05", "--repeats", "1"],
    "train": ["--timesteps", "1100", "--wide-timesteps", "1100", "--repeats", "1"],  # past learning_starts (1000)
    "memory": ["--capacity", "20000", "--same-process"],
    "scaling": ["--seconds", "0.05", "--repeats", "1"],
}
MIB = 1 << 20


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
@dataclass(frozen=True)
class Target:
    """A headline figure and its target: ``key`` of ``benchmark``'s JSON compared with ``bound``."""

    benchmark: str
    figure: str
    key: str
    op: str  # ">=" or "<="
    bound: float
    fmt: str
    applies: Callable[[dict[str, Any]], str | None] = lambda result: None  # why it does not apply, or None

    def value(self, result: dict[str, Any]) -> str:
        return self.fmt.format(result[self.key])

    def target(self) -> str:
        return f"{'at least' if self.op == '>=' else 'at most'} {self.fmt.format(self.bound)}"

    def met(self, result: dict[str, Any]) -> bool:
        value = float(result[self.key])
        return value >= self.bound if self.op == ">=" else value <= self.bound


def _per_headline(result: dict[str, Any]) -> str | None:
    case = (result["capacity"], result["batch_size"])
    if case == (1_000_000, 256):
        return None
    return f"measured at {case[0]:,} x {case[1]}; the target is for 1,000,000 x 256"


TARGETS = (
    Target("env", "agent-steps/s, 256 worlds x 4 agents, pheromone on", "agent_steps_per_s", ">=", 1e6, "{:,.0f}"),
    Target("env", "agent-steps/s against the SuperSuit path", "vs_supersuit", ">=", 20.0, "{:.1f}x"),
    Target(
        "per",
        "time of sample(256) + update_priorities against cpprb, 1,000,000 rows",
        "vs_cpprb",
        "<=",
        1.0,
        "{:.2f}x",
        _per_headline,
    ),
    Target("train", "PCDQN timesteps/s against SB3's DQN, 1 world x 4 agents", "vs_sb3_dqn", ">=", 0.75, "{:.2f}x"),
)


def miss_note(target: Target, result: dict[str, Any], load: list[float] | None) -> str:
    """One honest sentence or two on a missed target: the figures behind it and the known cost."""
    head = f"**{target.benchmark}: {target.figure} is {target.value(result)}, target {target.target()}.**"
    load_note = f" Load average when the run began: {load[0]:.2f}." if load else ""
    if target.key == "agent_steps_per_s":
        why = (
            " Absolute rates follow the machine's speed and load; they move by about 10% between runs on a"
            " shared machine, the ratio to SuperSuit much less." + load_note
        )
    elif target.key == "vs_supersuit":
        why = (
            f" Ours {result['agent_steps_per_s']:,.0f} against SuperSuit's "
            f"{result['supersuit_agent_steps_per_s']:,.0f} agent-steps/s."
        )
    elif target.key == "vs_cpprb":
        why = (
            f" Ours takes {result['ours_us']:.0f} us, cpprb {result['cpprb_us']:.0f} us. Ours pays a fixed"
            " cost per call (numpy calls per tree level, the running sum over the tree's top level, torch"
            " wrapping) that cpprb's C++ does not." + load_note
        )
    elif target.key == "vs_sb3_dqn":
        wide = [c for c in result.get("cases", []) if c.get("worlds") != result.get("n_worlds")]
        wide_note = f" At {wide[0]['worlds']} worlds the ratio is {wide[0]['vs_sb3_dqn']:.2f}x." if wide else ""
        why = (
            " PCDQN pays for its dueling head, the double-Q target's extra forward pass and the sum tree's"
            " sampling and priority updates, which SB3's DQN does not; the ratio moves by a few hundredths"
            " between runs." + wide_note + load_note
        )
    else:
        why = load_note
    return head + why


def judge(outcomes: dict[str, Outcome]) -> list[dict[str, Any]]:
    """Every target's row: benchmark, figure, value, target and status (met, missed, n/a, failed)."""
    rows = []
    for t in TARGETS:
        result = outcomes[t.benchmark].result if t.benchmark in outcomes else None
        if result is None:
            rows.append(
                {
                    "benchmark": t.benchmark,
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
                "benchmark": t.benchmark,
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


# ---------------------------------------------------------------------------------------- sections
def _columns(rows: list[dict[str, Any]], columns: tuple[str, ...]) -> list[dict[str, Any]]:
    return [{c: row.get(c) for c in columns} for row in rows]


def env_section(r: dict[str, Any]) -> list[str]:
    return [
        f"Headline: **{r['agent_steps_per_s']:,.0f} agent-steps/s** at {r['n_worlds']} worlds x {r['n_agents']} agents"
        f" (pheromone on, arrival deposit; active agents {r['active_agent_steps_per_s']:,.0f}/s), "
        f"**{r['vs_supersuit']:.1f}x** the SuperSuit path ({r['supersuit_copies']} one-world copies,"
        f" {r['supersuit_agent_steps_per_s']:,.0f} agent-steps/s). Median of {r['repeats']} x {r['seconds']:g} s,"
        " random actions, one process.",
        "",
        markdown_table(
            r["cases"],
            (
                "path",
                "worlds",
                "agents",
                "slots",
                "pheromone",
                "deposit",
                "agent_steps_per_s",
                "active_agent_steps_per_s",
                "active_share",
            ),
        ),
    ]


def per_section(r: dict[str, Any]) -> list[str]:
    return [
        f"Headline: **{r['ours_us']:.0f} us** against cpprb's **{r['cpprb_us']:.0f} us** for one "
        f"`sample({r['batch_size']}, beta={r['beta']})` + `update_priorities` at {r['capacity']:,} rows: "
        f"**{r['vs_cpprb']:.2f}x** cpprb's time. Median of {r['repeats']} x {r['seconds']:g} s, alternating, alpha "
        f"{r['alpha']}.",
        "",
        markdown_table(r["cases"], ("capacity", "batch", "ours_us", "cpprb_us", "vs_cpprb")),
        "",
        "Adding 1,024 rows (one VecEnv step of 256 worlds x 4 agents) to the full buffer, microseconds "
        "(`add`: the VecEnv-step path PCDQN calls; `add_transitions`: ready rows, like cpprb's `add`):",
        "",
        markdown_table(
            r["add_cases"],
            (
                "capacity",
                "rows",
                "ours_add_us",
                "ours_add_transitions_us",
                "cpprb_add_us",
                "add_vs_cpprb",
                "add_transitions_vs_cpprb",
            ),
        ),
    ]


def train_section(r: dict[str, Any]) -> list[str]:
    columns = [
        "worlds",
        "agents",
        "slots",
        "timesteps",
        "pcdqn_updates",
        "sb3_dqn_updates",
        "pcdqn_steps_per_s",
        "sb3_dqn_steps_per_s",
        "vs_sb3_dqn",
    ]
    if r["cases"] and "flags_off_vs_sb3_dqn" in r["cases"][0]:
        columns += ["pcdqn_flags_off_steps_per_s", "flags_off_vs_sb3_dqn"]
    settings = ", ".join(f"{k}={v}" for k, v in r["settings"].items())
    return [
        f"Headline: **{r['pcdqn_steps_per_s']:,.0f} timesteps/s**, **{r['vs_sb3_dqn']:.2f}x** SB3's DQN "
        f"({r['sb3_dqn_steps_per_s']:,.0f}) at {r['n_worlds']} world x {r['n_agents']} agents; median of "
        f"{r['repeats']} alternating `learn()` runs each, torch threads {r['torch_threads']}.",
        "",
        markdown_table(r["cases"], tuple(columns)),
        "",
        f"Both with net_arch {r['net_arch']} and PCDQN's defaults: {settings}.",
    ]


def memory_section(r: dict[str, Any]) -> list[str]:
    rows = [
        {
            "buffer": b["buffer"],
            "capacity": b["capacity"],
            "raw_mib": b["raw_bytes"] / MIB,
            "nbytes_mib": None if b["nbytes"] is None else b["nbytes"] / MIB,
            "rss_mib": None if b["rss_bytes"] is None else b["rss_bytes"] / MIB,
            "nbytes_vs_raw": b["nbytes_vs_raw"],
            "rss_vs_raw": b["rss_vs_raw"],
        }
        for b in r["buffers"]
    ]
    lines = []
    if r["nbytes_vs_raw"] is not None:
        rss = "" if r["rss_vs_raw"] is None else f", resident set growth **{r['rss_vs_raw']:.3f}x**"
        lines += [
            f"Headline: ours holds {r['capacity']:,} transitions in {r['nbytes'] / MIB:,.1f} MiB of arrays, "
            f"**{r['nbytes_vs_raw']:.3f}x** the raw bytes ({r['raw_bytes'] / MIB:,.1f} MiB){rss}.",
            "",
        ]
    obs = " x ".join(map(str, r["obs_shape"]))
    lines += [
        f"Raw bytes per transition: obs and next_obs as float32 (2 x {obs} x 4), the action in one "
        f"byte, the reward as float32, one done byte: {r['raw_row_bytes']} bytes; prioritized buffers add a "
        "float64 sum tree over exactly C leaves, (2C - 1) x 8 bytes. `nbytes` sums the numpy arrays reachable "
        "from the buffer's attributes (cpprb's storage is not reachable from Python: resident set only); "
        f"`rss` is resident set growth ({r['rss_method'] or 'unavailable'}, {r['isolation']}). MiB = 2^20 bytes.",
        "",
        markdown_table(rows),
    ]
    lines += ["", *(f"Skipped {s['buffer']}: {s['reason']}." for s in r["skipped"])] if r["skipped"] else []
    if r["fields"]:
        lines += ["", "Ours, array by array (arrays of at least 1 KiB):", "", markdown_table(r["fields"])]
    return lines


def scaling_section(r: dict[str, Any], per: dict[str, Any] | None) -> list[str]:
    columns = (
        "worlds",
        "agents",
        "slots",
        "size",
        "mines",
        "max_steps",
        "us_per_step",
        "us_per_agent_step",
        "us_per_active_agent_step",
        "active_share",
    )
    titles = {
        "worlds": "Worlds, 4 agents each (the paper task: 16x16, 15 mines, one-hot ids)",
        "agents": f"Agents per world at {r['slots_agents_axis']:,} slots (16x16, 15 mines, scalar ids)",
        "field": "Field size at 256 worlds x 4 agents (`grids/scale.yaml`'s mine density and trial length, scalar ids)",
    }
    ratios = r["agent_step_cost_ratios"]
    lines = [
        f"Environment cost in microseconds per vector step and per agent-step (median of {r['repeats']} x "
        f"{r['seconds']:g} s, random actions, pheromone on). Cost per agent-step: 1 world / 256 worlds "
        f"**{ratios['worlds_1_vs_256']:.1f}x**, 64 agents / 4 agents at equal slots "
        f"**{ratios['agents_64_vs_4']:.2f}x**, 64x64 / 16x16 **{ratios['field_64_vs_16']:.2f}x**.",
    ]
    for axis, title in titles.items():
        rows = [c for c in r["cases"] if c["axis"] == axis]
        lines += ["", f"{title}:", "", markdown_table(_columns(rows, columns))]
    if per is not None:
        smallest = {c["batch"]: c for c in per["cases"] if c["capacity"] == min(x["capacity"] for x in per["cases"])}
        rows = [
            {
                "capacity": c["capacity"],
                "batch": c["batch"],
                "ours_us": c["ours_us"],
                "cpprb_us": c["cpprb_us"],
                "ours_vs_smallest": c["ours_us"] / smallest[c["batch"]]["ours_us"],
                "cpprb_vs_smallest": c["cpprb_us"] / smallest[c["batch"]]["cpprb_us"],
            }
            for c in sorted(per["cases"], key=lambda c: (c["batch"], c["capacity"]))
        ]
        lines += [
            "",
            "Prioritized replay by capacity (the `per` rows above, by batch): microseconds per sample + update, "
            "and each against the smallest capacity's time:",
            "",
            markdown_table(rows),
        ]
    return lines


SECTIONS: dict[str, tuple[str, Callable[..., list[str]]]] = {
    "env": ("Environment throughput against SuperSuit", env_section),
    "per": ("Prioritized replay against cpprb", per_section),
    "train": ("Training throughput against SB3's DQN", train_section),
    "memory": ("Replay memory against raw bytes", memory_section),
    "scaling": ("Scaling: worlds, agents, field size, replay capacity", scaling_section),
}


def render(outcomes: dict[str, Outcome], meta: dict[str, Any], verdicts: list[dict[str, Any]]) -> str:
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
    memory = outcomes.get("memory")
    if memory is not None and memory.result is not None and memory.result.get("nbytes_vs_raw") is not None:
        r = memory.result
        rss = "" if r["rss_vs_raw"] is None else f" ({r['rss_vs_raw']:.3f}x by resident set growth)"
        lines += [
            "",
            f"Replay memory (no target): ours at {r['capacity']:,} transitions is {r['nbytes_vs_raw']:.3f}x "
            f"its raw bytes{rss}.",
        ]
    notes = [
        miss_note(t, outcomes[t.benchmark].result or {}, load)
        for t, v in zip(TARGETS, verdicts)
        if v["status"] == "missed"
    ]
    failed = [o for o in outcomes.values() if o.result is None]
    if notes or failed:
        lines += ["", "### Targets missed", ""]
        lines += [f"- {n}" for n in notes]
        lines += [f"- **{o.name} did not finish** (exit {o.returncode}): {o.stderr_tail}" for o in failed]
    per = outcomes.get("per")
    for name, outcome in outcomes.items():
        title, section = SECTIONS[name]
        lines += ["", f"## {title}", "", f"`{outcome.command}` ({outcome.wall_s:.0f} s)", ""]
        if outcome.result is None:
            lines.append(f"Did not finish: exit {outcome.returncode}, {outcome.stderr_tail}")
            continue
        body = section(outcome.result, per.result if per else None) if name == "scaling" else section(outcome.result)
        lines += body
        if outcome.stdout:
            lines += ["", "<details><summary>stdout</summary>", "", "```", *outcome.stdout, "```", "", "</details>"]
    return "\n".join(lines) + "\n"


# ------------------------------------------------------------------------------------------- writing
def write_atomic(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` through a temporary file in the same folder and ``os.replace``."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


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
    start = time.perf_counter()
    outcomes = {name: run_benchmark(name, QUICK_ARGS[name] if args.quick else []) for name in ORDER}
    wall = time.perf_counter() - start
    verdicts = judge(outcomes)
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
    write_atomic(json_path, json.dumps(document, indent=1) + "\n")
    write_atomic(out, render(outcomes, meta, verdicts))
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
