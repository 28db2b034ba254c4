"""Replay memory: bytes of PrioritizedReplayBuffer holding C transitions of the paper task, against raw bytes.

The paper task's spaces: the observation Box of ``make_minefield_vec_env(n_agents=4, size=16,
n_mines=15)`` (34 float32) and Discrete(8) actions. Every buffer is filled to capacity with random
rows (untimed, in chunks), then measured two ways:

- ``nbytes``: the sum of ``ndarray.nbytes`` over the buffer's numpy arrays, found by walking its
  attributes (the sum tree included; an array and its views count once);
- ``rss``: the growth of the process's resident set size from just before the buffer is built to
  just after it is full (psutil if installed, else ``/proc/self/statm``).

*Raw* bytes are what the stored fields strictly need, per transition: obs and next_obs as float32
(2 x obs_dim x 4), the action in the fewest whole bytes that hold ``n - 1`` (1 for Discrete(8)), the
reward as float32 (4), one done byte (terminal; a timeout bootstraps, so it folds into done), and
for a prioritized buffer a float64 sum tree over exactly C leaves, (2C - 1) x 8 bytes in all. The
bootstrap discount is left out (constant gamma at ``n_steps=1``). ``ratio = measured / raw``.

Buffers: ours (``sb3_pcdqn.PrioritizedReplayBuffer``), cpprb's ``PrioritizedReplayBuffer`` (the
``per`` benchmark's fields; RSS only, its storage is not reachable from Python) and SB3's own
``ReplayBuffer`` (``optimize_memory_usage=False``, uniform: no priorities in its raw bytes). By default
each is measured in a fresh Python process of its own, one after the other.
"""

from __future__ import annotations

import argparse
import ctypes
import gc
import importlib
import importlib.metadata
import json
import math
import os
import subprocess
import sys
from collections.abc import Callable, Iterator, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks._common import Declaration, markdown_table, print_table

TASK: dict[str, Any] = {"n_agents": 4, "size": 16, "n_mines": 15}
N_ACTIONS = 8
CAPACITY = 1_000_000
BUFFERS = ("ours", "cpprb", "sb3")
PRIORITIZED = frozenset({"ours", "cpprb"})
MODULES = {"ours": "sb3_pcdqn", "cpprb": "cpprb", "sb3": "stable_baselines3.common.buffers"}
ALPHA, PRIO_EPS = 0.6, 1e-6
FILL_CHUNK = 65_536
DATA_SEED = 0
MAX_GIB = 6.0
MIB = 1 << 20
DISTRIBUTIONS = ("sb3-pcdqn", "cpprb", "stable-baselines3", "numpy")


# ---------------------------------------------------------------------------------------- raw bytes
def action_bytes(n: int) -> int:
    """Fewest whole bytes that hold every action index 0 .. n - 1 (at least 1)."""
    return max(1, math.ceil(math.log2(max(n, 2)) / 8))


def raw_row_bytes(obs_dim: int, n_actions: int) -> int:
    """Raw bytes of one stored transition: obs + next_obs (float32), action, reward (float32), done (1 byte)."""
    return 2 * obs_dim * 4 + action_bytes(n_actions) + 4 + 1


def raw_bytes(capacity: int, obs_dim: int, n_actions: int, prioritized: bool) -> int:
    """Raw bytes of ``capacity`` transitions, plus a float64 sum tree over ``capacity`` leaves if prioritized."""
    tree = (2 * capacity - 1) * 8 if prioritized else 0
    return capacity * raw_row_bytes(obs_dim, n_actions) + tree


def raw_field_bytes(obs_dim: int, n_actions: int, capacity: int) -> dict[str, float]:
    """Raw bytes per transition of each of ours' array fields (fields not listed are not needed: 0)."""
    return {
        "observations": obs_dim * 4,
        "next_observations": obs_dim * 4,
        "actions": action_bytes(n_actions),
        "rewards": 4,
        "dones": 1,
        "tree.nodes": (2 * capacity - 1) * 8 / capacity,
    }


# ----------------------------------------------------------------------------------------- measuring
def installed_versions(names: tuple[str, ...]) -> dict[str, str]:
    """Version of each of ``names`` that is installed (a missing one is left out)."""
    out = {}
    for name in names:
        try:
            out[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            pass
    return out


def rss_reader() -> tuple[str | None, Callable[[], int] | None]:
    """(method, function returning this process's resident set size in bytes); (None, None) if unknown."""
    try:
        import psutil
    except ImportError:
        pass
    else:
        proc = psutil.Process()
        return "psutil", lambda: int(proc.memory_info().rss)
    if os.path.exists("/proc/self/statm"):
        page = os.sysconf("SC_PAGE_SIZE")

        def statm() -> int:
            with open("/proc/self/statm") as f:
                return int(f.read().split()[1]) * page

        return "/proc/self/statm", statm
    return None, None


def available_bytes() -> int | None:
    """Memory available to new allocations (psutil, else ``MemAvailable`` of /proc/meminfo); None if unknown."""
    try:
        import psutil
    except ImportError:
        pass
    else:
        return int(psutil.virtual_memory().available)
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return None


def release_free_memory() -> None:
    """Collect garbage and hand the allocator's free pages back to the OS (glibc's ``malloc_trim``; else nothing)."""
    gc.collect()
    try:
        ctypes.CDLL(None).malloc_trim(0)
    except (AttributeError, OSError):
        pass


def array_fields(obj: Any, max_depth: int = 4) -> list[dict[str, Any]]:
    """Every numpy array reachable from ``obj``'s attributes (dicts, lists, nested objects), each owner once.

    A view counts as the array that owns its memory, under the first path that reaches it. Returns
    ``{"field", "dtype", "shape", "nbytes"}`` rows in the order found.
    """
    found: list[dict[str, Any]] = []
    seen: set[int] = set()

    def walk(value: Any, path: str, depth: int) -> None:
        if id(value) in seen or depth > max_depth:
            return
        if isinstance(value, np.ndarray):
            owner = value
            while isinstance(owner.base, np.ndarray):
                owner = owner.base
            if id(owner) not in seen:
                seen.add(id(owner))
                found.append(
                    {"field": path, "dtype": str(owner.dtype), "shape": list(owner.shape), "nbytes": int(owner.nbytes)}
                )
            seen.add(id(value))
            return
        seen.add(id(value))
        if isinstance(value, dict):
            items = [(str(k), v) for k, v in value.items()]
        elif isinstance(value, (list, tuple)):
            items = [(str(i), v) for i, v in enumerate(value)]
        elif hasattr(value, "__dict__") and not isinstance(value, type) and not callable(value):
            items = list(vars(value).items())
        else:
            return
        for name, child in items:
            walk(child, f"{path}.{name}" if path else name, depth + 1)

    walk(obj, "", 0)
    return found


class Rows:
    """Random rows for filling, regenerated in place chunk by chunk (obs and next_obs fresh every chunk)."""

    def __init__(self, obs_dim: int, chunk: int) -> None:
        self.rng = np.random.default_rng(DATA_SEED)
        # written now, so that their pages are resident before the baseline is read
        self.obs = self.rng.random((chunk, obs_dim), dtype=np.float32)
        self.next_obs = self.rng.random((chunk, obs_dim), dtype=np.float32)
        self.act = self.rng.integers(0, N_ACTIONS, chunk, dtype=np.int64)
        self.rew = self.rng.standard_normal(chunk).astype(np.float32)
        self.done = (self.rng.random(chunk) < 0.05).astype(np.float32)
        self.timeout = (self.rng.random(chunk) < 0.01).astype(np.float32)
        self.discount = np.full(chunk, 0.99, dtype=np.float32)

    def chunks(self, capacity: int) -> Iterator[tuple[int, int]]:
        """Yield ``(start, m)`` over ``capacity`` rows, refreshing the observations before each chunk."""
        for start in range(0, capacity, len(self.act)):
            m = min(len(self.act), capacity - start)
            self.rng.random(out=self.obs, dtype=np.float32)
            self.rng.random(out=self.next_obs, dtype=np.float32)
            yield start, m


def build_and_fill(name: str, capacity: int, obs_space: Any, rows: Rows) -> Any:
    """Build buffer ``name`` at ``capacity`` and fill it completely with ``rows`` (every page written)."""
    from gymnasium import spaces

    actions = spaces.Discrete(N_ACTIONS)
    if name == "ours":
        import sb3_pcdqn

        ours = sb3_pcdqn.PrioritizedReplayBuffer(
            capacity, obs_space, actions, device="cpu", n_envs=1, alpha=ALPHA, prio_eps=PRIO_EPS, seed=0
        )
        for _, m in rows.chunks(capacity):
            ours.add_transitions(
                rows.obs[:m], rows.next_obs[:m], rows.act[:m], rows.rew[:m], rows.done[:m], rows.discount[:m]
            )
        assert ours.size() == capacity
        return ours
    if name == "cpprb":
        import cpprb

        dim = obs_space.shape
        theirs = cpprb.PrioritizedReplayBuffer(
            capacity,
            {"obs": {"shape": dim}, "next_obs": {"shape": dim}, "act": {"dtype": np.int64}, "rew": {}, "done": {}},
            alpha=ALPHA,
            eps=PRIO_EPS,
        )
        for _, m in rows.chunks(capacity):
            theirs.add(
                obs=rows.obs[:m], next_obs=rows.next_obs[:m], act=rows.act[:m], rew=rows.rew[:m], done=rows.done[:m]
            )
        assert theirs.get_stored_size() == capacity
        return theirs
    if name == "sb3":
        from stable_baselines3.common.buffers import ReplayBuffer

        sb3 = ReplayBuffer(
            capacity,
            obs_space,
            actions,
            device="cpu",
            n_envs=1,
            optimize_memory_usage=False,
            handle_timeout_termination=True,
        )
        # add() takes one row per call at n_envs=1; write the same slots it writes, a chunk at a time
        for start, m in rows.chunks(capacity):
            end = start + m
            sb3.observations[start:end, 0] = rows.obs[:m]
            sb3.next_observations[start:end, 0] = rows.next_obs[:m]
            sb3.actions[start:end, 0, 0] = rows.act[:m]
            sb3.rewards[start:end, 0] = rows.rew[:m]
            sb3.dones[start:end, 0] = rows.done[:m]
            sb3.timeouts[start:end, 0] = rows.timeout[:m]
        sb3.pos, sb3.full = 0, True
        assert sb3.size() == capacity
        return sb3
    raise ValueError(f"unknown buffer {name!r}; known: {', '.join(BUFFERS)}")


def estimated_bytes(name: str, capacity: int, obs_dim: int) -> int:
    """Generous size of buffer ``name`` before building it (to skip one that would not fit): 1.25x its arrays."""
    row = 2 * obs_dim * 4 + 8 + 4 * 4  # observations, an int64 action, four float32 columns
    tree = 4 * (1 << (capacity - 1).bit_length()) * 8 if name in PRIORITIZED else 0  # two trees of 2 x leaves
    return int(1.25 * (capacity * row + tree))


def measure_one(name: str, capacity: int, obs_space: Any) -> dict[str, Any]:
    """Build and fill buffer ``name`` in this process; returns its row (bytes, ratios, fields)."""
    method, rss = rss_reader()
    obs_dim = int(np.prod(obs_space.shape))
    rows = Rows(obs_dim, min(FILL_CHUNK, capacity))
    importlib.import_module(MODULES[name])  # imports are not the buffer's memory
    release_free_memory()
    before = rss() if rss else None
    buf = build_and_fill(name, capacity, obs_space, rows)
    gc.collect()
    after = rss() if rss else None
    fields = None if name == "cpprb" else array_fields(buf)
    del buf
    release_free_memory()  # a later buffer in this process then starts from pages the OS got back
    raw = raw_bytes(capacity, obs_dim, N_ACTIONS, name in PRIORITIZED)
    nbytes = None if fields is None else sum(f["nbytes"] for f in fields)
    rss_growth = None if before is None or after is None else after - before
    return {
        "buffer": name,
        "capacity": capacity,
        "raw_bytes": raw,
        "nbytes": nbytes,
        "rss_bytes": rss_growth,
        "nbytes_vs_raw": None if nbytes is None else nbytes / raw,
        "rss_vs_raw": None if rss_growth is None else rss_growth / raw,
        "rss_method": method,
        "fields": fields,
    }


def measure_in_subprocess(name: str, capacity: int) -> dict[str, Any]:
    """``measure_one`` in a fresh ``python -m benchmarks memory --same-process`` process; returns its row."""
    root = Path(__file__).resolve().parents[1]
    cmd = [
        sys.executable,
        "-m",
        "benchmarks",
        "memory",
        "--capacity",
        str(capacity),
        "--buffers",
        name,
        "--same-process",
    ]
    proc = subprocess.run(cmd, cwd=root, capture_output=True, text=True, check=False)
    if proc.returncode != 0:
        tail = proc.stderr.strip().splitlines()[-1:] or ["no output"]
        raise RuntimeError(f"measuring {name} failed (exit {proc.returncode}): {tail[0]}")
    rows = json.loads(proc.stdout.strip().splitlines()[-1])["buffers"]
    return dict(rows[0])


def observation_space() -> Any:
    """The paper task's observation Box (``make_minefield_vec_env(n_agents=4, size=16, n_mines=15)``)."""
    import sb3_pcdqn

    env = sb3_pcdqn.make_minefield_vec_env(**TASK)
    space = env.observation_space
    env.close()
    return space


# ------------------------------------------------------------------------------------------- the CLI
def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``python -m benchmarks memory``: capacity, buffers, memory limit, isolation."""
    parser.add_argument("--capacity", type=int, default=CAPACITY, help="transitions held (default %(default)s)")
    parser.add_argument(
        "--buffers", nargs="+", choices=BUFFERS, default=list(BUFFERS), help="buffers to measure (default: all)"
    )
    parser.add_argument(
        "--max-gib",
        type=float,
        default=MAX_GIB,
        help="skip a comparator whose estimated size exceeds this (or half the available memory) (default %(default)s)",
    )
    parser.add_argument(
        "--same-process",
        action="store_true",
        help="measure the buffers one after the other in this process (default: each in a fresh process)",
    )


def _mib(value: int | None) -> float | None:
    return None if value is None else value / MIB


def run(args: argparse.Namespace) -> dict[str, Any]:
    """Measure every buffer, print the tables, return the JSON summary."""
    if args.capacity < 1:
        raise SystemExit("--capacity must be >= 1")
    space = observation_space()
    obs_dim = int(np.prod(space.shape))
    avail = available_bytes()
    limit = args.max_gib * (1 << 30) if avail is None else min(args.max_gib * (1 << 30), avail / 2)
    names = list(dict.fromkeys(args.buffers))
    rows: list[dict[str, Any]] = []
    skipped: list[dict[str, str]] = []
    for name in names:
        need = estimated_bytes(name, args.capacity, obs_dim)
        if name == "cpprb" and "cpprb" not in installed_versions(("cpprb",)):
            skipped.append({"buffer": name, "reason": "cpprb is not installed"})
            continue
        if need > limit:
            reason = f"needs about {need / (1 << 30):.1f} GiB, over the limit of {limit / (1 << 30):.1f} GiB"
            if name == "ours":
                raise SystemExit(f"ours {reason}; lower --capacity or raise --max-gib")
            skipped.append({"buffer": name, "reason": reason})
            continue
        rows.append(
            measure_one(name, args.capacity, space) if args.same_process else measure_in_subprocess(name, args.capacity)
        )

    method = next((r["rss_method"] for r in rows if r["rss_method"]), None)
    print(
        f"replay memory at capacity {args.capacity:,} (obs {tuple(space.shape)} float32, Discrete({N_ACTIONS})), MiB; "
        f"rss = resident set growth ({method or 'unavailable'}), "
        f"{'same process' if args.same_process else 'one fresh process per buffer'}"
    )
    print_table(
        [
            {
                "buffer": r["buffer"],
                "capacity": r["capacity"],
                "raw_mib": _mib(r["raw_bytes"]),
                "nbytes_mib": _mib(r["nbytes"]),
                "rss_mib": _mib(r["rss_bytes"]),
                "nbytes_vs_raw": r["nbytes_vs_raw"],
                "rss_vs_raw": r["rss_vs_raw"],
                "nbytes_per_transition": None if r["nbytes"] is None else r["nbytes"] / r["capacity"],
            }
            for r in rows
        ]
    )
    for s in skipped:
        print(f"skipped {s['buffer']}: {s['reason']}")
    raw_fields = raw_field_bytes(obs_dim, N_ACTIONS, args.capacity)
    ours = next((r for r in rows if r["buffer"] == "ours"), None)
    fields: list[dict[str, Any]] = []
    if ours is not None and ours["fields"]:
        fields = [
            {
                "field": f["field"],
                "dtype": f["dtype"],
                "shape": " x ".join(str(n) for n in f["shape"]) or "()",
                "mib": f["nbytes"] / MIB,
                "bytes_per_transition": f["nbytes"] / args.capacity,
                "raw_per_transition": raw_fields.get(f["field"], 0),
            }
            for f in ours["fields"]
            if f["nbytes"] >= 1024  # the spaces' bounds and other small arrays are in the total, not here
        ]
        print()
        print("ours, arrays of at least 1 KiB (all arrays are in nbytes above)")
        print_table(fields)
    raw_row = raw_row_bytes(obs_dim, N_ACTIONS)
    print()
    print(
        f"raw = {2 * obs_dim * 4} (obs + next_obs float32) + {action_bytes(N_ACTIONS)} (action) + 4 (reward) "
        f"+ 1 (done) = {raw_row} bytes per transition, + (2C - 1) x 8 bytes of float64 sum tree if prioritized"
    )
    if ours is not None:
        print(
            f"ours / raw at capacity {args.capacity:,}: nbytes {ours['nbytes_vs_raw']:.3f}x"
            + ("" if ours["rss_vs_raw"] is None else f", rss {ours['rss_vs_raw']:.3f}x")
        )
    return {
        "capacity": args.capacity,
        "obs_shape": list(space.shape),
        "n_actions": N_ACTIONS,
        "raw_row_bytes": raw_row,
        "raw_bytes": None if ours is None else ours["raw_bytes"],
        "nbytes": None if ours is None else ours["nbytes"],
        "rss_bytes": None if ours is None else ours["rss_bytes"],
        "nbytes_vs_raw": None if ours is None else ours["nbytes_vs_raw"],
        "rss_vs_raw": None if ours is None else ours["rss_vs_raw"],
        "rss_method": method,
        "isolation": "same-process" if args.same_process else "subprocess",
        "max_gib": args.max_gib,
        "versions": installed_versions(DISTRIBUTIONS),
        "buffers": rows,
        "fields": fields,
        "skipped": skipped,
    }


# ------------------------------------------------------------------------------------------ report
def section(r: dict[str, Any], results: Mapping[str, dict[str, Any]]) -> list[str]:
    """The report's section: the headline sentence, what raw bytes are, every buffer's row and ours by array."""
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


def headline(r: dict[str, Any]) -> str | None:
    """The line under the report's headline table: ours against its raw bytes (a figure without a target)."""
    if r.get("nbytes_vs_raw") is None:
        return None
    rss = "" if r["rss_vs_raw"] is None else f" ({r['rss_vs_raw']:.3f}x by resident set growth)"
    return (
        f"Replay memory (no target): ours at {r['capacity']:,} transitions is {r['nbytes_vs_raw']:.3f}x "
        f"its raw bytes{rss}."
    )


DECLARATION = Declaration(
    order=40,
    quick_args=("--capacity", "20000", "--same-process"),
    title="Replay memory against raw bytes",
    section=section,
    headline=headline,
)
