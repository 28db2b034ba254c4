"""Counter-based random numbers, vectorised over worlds.

Every world owns a generator keyed by (seed, world); a draw is a pure function of that key and a
counter (trial, attempt, step, ...), computed with the splitmix64 finaliser in uint64 numpy
arithmetic. Many worlds draw in one array operation, and trial t of world w gets the same numbers
whatever the number of worlds, the order of resets or the other worlds' histories.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from sb3_pcdqn.errors import short_repr

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)
_S30, _S27, _S31, _S11 = np.uint64(30), np.uint64(27), np.uint64(31), np.uint64(11)
_INV53 = 1.0 / float(1 << 53)

# stream tags keep unrelated draws apart
STREAM_PLACEMENT = 1
STREAM_ATTRACTOR = 2


def _mix(z: np.ndarray) -> np.ndarray:
    """splitmix64 finaliser on a uint64 array (wrapping arithmetic)."""
    z = (z ^ (z >> _S30)) * _M1
    z = (z ^ (z >> _S27)) * _M2
    return z ^ (z >> _S31)


def hash_keys(*parts: np.ndarray | int) -> np.ndarray:
    """Combine non-negative integer arrays (broadcast together) into one uint64 key per element."""
    with np.errstate(over="ignore"):
        h = _mix(np.asarray(parts[0], dtype=np.uint64) + _GOLDEN)
        for part in parts[1:]:
            h = _mix(h ^ (np.asarray(part, dtype=np.uint64) * _GOLDEN + _GOLDEN))
        return h


def hash_counter(keys: np.ndarray, counter: np.ndarray) -> np.ndarray:
    """One mix of ``keys`` with a counter below 2**63 (cheaper than :func:`hash_keys` for hot paths)."""
    with np.errstate(over="ignore"):
        return _mix(np.asarray(keys, dtype=np.uint64) + np.asarray(counter, dtype=np.uint64) * _GOLDEN)


def hash_seq(keys: np.ndarray, n: int) -> np.ndarray:
    """(len(keys), n) uint64: the first n outputs of the splitmix64 sequence started at each key."""
    with np.errstate(over="ignore"):
        steps = (np.arange(1, n + 1, dtype=np.uint64) * _GOLDEN)[None, :]
        return _mix(keys.astype(np.uint64)[:, None] + steps)


def uniform(keys: np.ndarray) -> np.ndarray:
    """Map uint64 keys to floats in [0, 1)."""
    return (keys >> _S11).astype(np.float64) * _INV53


def seed_to_int(seed: int | None) -> int:
    """A non-negative 63-bit seed; None draws fresh entropy from the OS."""
    if seed is None:
        return int(np.random.SeedSequence().generate_state(1, dtype=np.uint64)[0] >> np.uint64(1))
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or not 0 <= seed < 1 << 63:
        raise ValueError(f"seed must be an integer in [0, 2**63 - 1] or None, got {short_repr(seed)}")
    return int(seed)


def seed_groups(seed: int | Sequence[int] | None, n_worlds: int) -> list[int]:
    """The seeds of equal groups of ``n_worlds`` worlds: ``[seed]`` for one seed (or None), else one per group.

    A list or tuple needs a length that divides ``n_worlds``; each entry is a seed as :func:`seed_to_int` takes.
    """
    if not isinstance(seed, (list, tuple)):
        return [seed_to_int(seed)]  # type: ignore[arg-type]
    if not seed or n_worlds % len(seed):
        raise ValueError(f"seed: {len(seed)} seeds cannot split {n_worlds} worlds into equal groups")
    return [seed_to_int(s) for s in seed]
