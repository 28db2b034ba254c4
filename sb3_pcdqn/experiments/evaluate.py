"""Evaluate a saved model: greedy trials on the env its config describes, a trials CSV, a GIF (SPEC 6).

A model zip written by the runner is an SB3 zip (``model.save``) with one extra member,
``sb3_pcdqn.yaml``, holding the run's resolved config (``RunConfig.to_dict``):

=========  ===========================================================================================
key        content
=========  ===========================================================================================
learner    ``pcdqn``, ``sb3_dqn`` or ``qrdqn``
env        the minefield knobs, as given to :func:`sb3_pcdqn.make_minefield_vec_env`
algo       the learner's kwargs (checked as a grid file's ``algo``); the network is built from
           ``net_arch`` (all learners, default ``[256]``), ``dueling`` (default True) and
           ``dueling_net_arch`` (default ``[]``) for pcdqn, ``n_quantiles`` (default 50) for qrdqn
           (each also read from ``algo.policy_kwargs``)
train      ``trials``, ``interval``, ``n_worlds`` (the evaluation's default number of worlds)
name, ...  ``name``, ``run_id``, ``cell``, ``seed``: not used here
=========  ===========================================================================================

A zip without that member takes its config from ``config.yaml`` beside it (the run folder's). A zip saved
by the library's own ``PCDQN.save`` (or SB3's ``save``) records neither: pass its config by path
(``config=``, ``sb3-pcdqn evaluate --config FILE``), either

- a run config: a run folder's ``config.yaml``, the mapping above (it holds ``learner``, ``run_id``,
  ``cell`` or ``seed``); or
- a grid file (any other mapping), read by :func:`sb3_pcdqn.experiments.config.load_grid`: ``variant``
  (default: the file's first, as ``sb3-pcdqn train`` takes it) must name exactly one cell of the grid
  (its runs differ in ``seed`` only, which does not matter here), and that cell's resolved run is
  the config. A grid naming more than ``MAX_GRID_RUNS`` runs is refused before it is expanded.

**A config given by path wins over the zip's own member**, which is then never opened. It is read as
the member is: at most ``MAX_CONFIG_BYTES`` (a file that is not a regular file, or larger, is refused
unread) and by ``yaml.safe_load``, then checked as the member is.

**Loading is safe by default.** An SB3 zip's ``data`` member stores objects (schedules, spaces, the
policy class, ...) as cloudpickle, and unpickling runs whatever code the file's author put there.
Without ``trust`` exactly two members are read (one, when a config is given by path), and nothing is
unpickled:

- ``sb3_pcdqn.yaml`` (or ``config.yaml`` beside the zip), at most 256 KiB, by ``yaml.safe_load``;
- ``policy.pth``, at most 1 GiB, by ``torch.load(..., weights_only=True)``, which accepts only
  tensors and plain containers.

The network is built from the config and must take exactly the saved tensors. ``data`` and the other
members are never opened. Pass ``trust=True`` only for zips you made yourself: after the same checks
it loads through the learner's own ``load``, which unpickles ``data``.

**Every evaluation is bounded.** Whatever the config says, one evaluation builds and steps at most
what a real run could have: the env's own bounds (:meth:`sb3_pcdqn.envs.config.MinefieldConfig.validate`:
``size`` <= 256, ``n_agents`` <= 1024, ``sense_range`` <= 256, ``max_steps`` <= 10000, ...), at most
``MAX_CELLS`` cells and ``MAX_SLOTS`` agents over all worlds, and one step (all worlds at once) that
senses at most ``MAX_STEP_SENSE`` cells (sonar rays and attractor discs), takes at most
``MAX_STEP_MACS`` multiply-adds through the network and holds at most ``MAX_STEP_UNITS`` numbers in
one layer (the network's layers are at most 64 of at most 4096 units, ``n_quantiles`` at most 1000:
the grid schema's bounds). A world finishes a trial at least every ``max_steps`` steps, so ``trials``
trials of ``n_worlds`` worlds take at most ``ceil(trials / n_worlds) * max_steps`` such steps, and the
GIF at most 600 more (one a frame; its frames hold at most 2**26 pixels together). ``train.trials``
and ``train.interval`` are checked but not used.

Anything wrong with the file (not a zip, damaged, from another package, a config or weights that do
not describe a model of this package, a config beyond those bounds) is a ``ValueError`` (a missing
file: ``FileNotFoundError``) whose message is one line naming the file and the problem.
"""

from __future__ import annotations

import dataclasses
import io
import math
import os
import pickle
import re
import reprlib
import secrets
import stat
import warnings
import zipfile
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch as th
import yaml
from gymnasium import spaces
from stable_baselines3.common.policies import BasePolicy

from sb3_pcdqn.envs.config import MinefieldConfig
from sb3_pcdqn.envs.core import OUTCOMES
from sb3_pcdqn.envs.render import _AGENTS, render_world
from sb3_pcdqn.envs.vec_env import make_minefield_vec_env
from sb3_pcdqn.envs.records import outcome_rates
from sb3_pcdqn.rollouts import run_trials
from sb3_pcdqn.experiments.config import (
    ALGO_SCHEMA,
    LEARNERS,
    TOP_KEYS,
    TRAIN_SCHEMA,
    ConfigError,
    RunConfig,
    load_grid,
)
from sb3_pcdqn.experiments.files import write_atomic
from sb3_pcdqn.experiments.runner import CONFIG_MEMBER, trials_csv

FALLBACK_CONFIG = "config.yaml"
"""The run folder's config, read when the zip has no ``CONFIG_MEMBER`` (``sb3_pcdqn.yaml``)."""
POLICY_MEMBER = "policy.pth"
"""The zip member holding the policy's state dict (online and target networks)."""
MAX_CONFIG_BYTES = 1 << 18
"""Largest config read (256 KiB; a run config takes about 1 KiB, and the safe YAML parser, pure Python,
may take seconds on a crafted text of this size)."""
MAX_POLICY_BYTES = 1 << 30
"""Largest ``policy.pth`` read (1 GiB; a [256] network for 64 agents takes about 200 KiB)."""
MAX_CELLS = 1 << 24
"""Largest evaluation env built from a saved config, in cells over all worlds (n_worlds x size^2)."""
MAX_SLOTS = 1 << 16
"""Largest evaluation env built from a saved config, in agents over all worlds (n_worlds x n_agents)."""
MAX_STEP_SENSE = 1 << 24
"""Most cells one evaluation step senses over all agents: each agent's 8 sonar rays of ``sense_range``
cells, plus its attractor disc (the cells within ``sense_range``) when the pheromone medium is on. The
env holds a few numbers per sensed cell (measured: 260 MB more for 15 million cells, 1024 agents of
sense_range 68), so a step stays well below 1 GiB; the paper's ``sense_range`` 5 (121 cells an agent)
fits ``MAX_SLOTS`` agents."""
MAX_STEP_MACS = 1 << 33
"""Most multiply-adds of the network over one evaluation step (all agents of all worlds in one batch):
about half a second on two CPU cores; 65536 agents through ``net_arch`` [256, 256], or 4096 through
[1024, 1024], fit."""
MAX_STEP_UNITS = 1 << 26
"""Most numbers of one layer's output (or of the observations) over one evaluation step: 256 MiB of
float32; 65536 agents through 1024 units fit."""
MAX_GRID_RUNS = 10_000
"""Most runs a grid file given as ``config`` may name (it is expanded in full, about 0.1 ms a run)."""
_MANY_RUNS = 10**12  # runs of a grid counted no further

_RUN_KEYS = tuple(f.name for f in dataclasses.fields(RunConfig))
_RUN_ONLY_KEYS = tuple(k for k in _RUN_KEYS if k not in TOP_KEYS)  # a mapping holding one is a run config
_NETWORK_KEYS = ("net_arch", "dueling", "dueling_net_arch", "n_quantiles")
_DEFAULT_NET_ARCH = [256]
_DEFAULT_N_QUANTILES = 50
# the names of a known network's tensors (online and target), for a hint when the saved weights are of
# another kind than the config's learner: (pattern every key matches, learner or None, what it is)
_FAMILIES = ((r"quantile_net(_target)?\.", "qrdqn", "a qrdqn network"),
             (r"q_net(_target)?\.q_net\.(trunk|q|value|advantage)", "pcdqn", "a pcdqn network"),
             (r"q_net(_target)?\.q_net\.\d", "sb3_dqn", "an sb3_dqn network"),
             (r"(mlp_extractor|action_net|value_net)\.", None, "an actor-critic policy (PPO, A2C), not a Q-network"),
             (r"(actor|critic)(_target)?\.", None, "an actor-critic policy (SAC, TD3, DDPG), not a Q-network"))
_GIF_TRIALS = 3  # trials of one world drawn in the GIF (fewer when fewer are evaluated)
_GIF_MAX_FRAMES = 600
_GIF_MAX_PIXELS = 1 << 26  # pixels of all frames together (held as RGB until the GIF is encoded: 192 MiB)
_GIF_FRAME_MS = 250  # 4 fps
_GIF_TRIAL_END_MS = 1000  # the last frame of a trial stays longer
_GIF_CELL = 24  # pixels per cell, fewer on fields wider than _GIF_MAX_SIDE pixels
_GIF_MAX_SIDE = 1024
_GIF_BANNER = 14  # pixels of the caption above each frame
_CRASHES = (OUTCOMES.index("hit_mine") + 1, OUTCOMES.index("collision") + 1)  # outcome codes marked x

_REPR = reprlib.Repr()
_REPR.maxstring = _REPR.maxother = 60


def _one_line(text: object, limit: int = 300) -> str:
    """``text`` on one line: control characters and whitespace runs become one space, then cut to ``limit``."""
    flat = " ".join(re.sub(r"\x1b\[[0-9;]*m|[\x00-\x1f\x7f]", " ", str(text)).split())
    return flat if len(flat) <= limit else flat[: limit - 3] + "..."


def _show(value: Any) -> str:
    """A short one-line repr of a value read from a file (bounded even for huge or self-referencing ones)."""
    return _one_line(_REPR.repr(value), limit=120)


def _name(key: Any) -> str:
    """A key read from a file, for a message: as it is if a short string, else its short repr."""
    return key if isinstance(key, str) and key.isprintable() and len(key) <= 60 else _show(key)


def _size(n: int) -> str:
    """A limit in words: ``1 GiB``, ``256 KiB`` (limits are powers of two)."""
    for unit, shift in (("GiB", 30), ("MiB", 20), ("KiB", 10)):
        if n >= 1 << shift:
            return f"{n >> shift} {unit}"
    return f"{n} bytes"


@dataclass(frozen=True)
class _SavedModel:
    """What a model zip holds, read and checked: its config, the task and network it describes, the weights."""

    config: dict[str, Any]
    source: str  # where the config was read from, for messages
    task: MinefieldConfig
    network: dict[str, Any]  # the policy constructor's network kwargs
    state: dict[str, th.Tensor]


# ---------------------------------------------------------------------------- reading the zip
def _check_path(zip_path: Path) -> None:
    try:
        mode = zip_path.stat().st_mode
    except FileNotFoundError:
        raise FileNotFoundError(f"{zip_path}: no such file") from None
    except OSError as e:
        raise ValueError(f"{zip_path}: cannot be read ({e.strerror or e})") from None
    if stat.S_ISDIR(mode):
        inside = zip_path / "model.zip"
        hint = f"; did you mean {inside}?" if inside.is_file() else ""
        raise ValueError(f"{zip_path}: is a folder, not a model zip{hint}")
    if not stat.S_ISREG(mode):
        raise ValueError(f"{zip_path}: not a regular file, so not a model zip")


@contextmanager
def _archive(zip_path: Path) -> Iterator[zipfile.ZipFile]:
    """The zip, open; any failure to read its directory is a ``ValueError`` naming the file."""
    _check_path(zip_path)
    try:
        f = open(zip_path, "rb")
    except OSError as e:
        raise ValueError(f"{zip_path}: cannot be read ({e.strerror or e})") from None
    with f:
        if os.fstat(f.fileno()).st_size == 0:
            raise ValueError(f"{zip_path}: empty file (0 bytes), not a model zip")
        try:
            archive = zipfile.ZipFile(f)
        except Exception as e:  # BadZipFile, and ValueError, OSError, EOFError, ... on a damaged directory
            raise ValueError(f"{zip_path}: not a zip file, or a corrupted one ({_one_line(e)})") from None
        with archive:
            yield archive


def _read_member(archive: zipfile.ZipFile, name: str, limit: int, zip_path: Path) -> bytes:
    """The bytes of member ``name``, refused unread if it declares more than ``limit`` bytes."""
    info = archive.getinfo(name)

    def too_big(size: str) -> ValueError:
        return ValueError(f"{zip_path}: member {name!r} holds {size} bytes uncompressed, more than the "
                          f"{_size(limit)} this reader accepts; the zip is damaged or not a model zip")

    if info.file_size > limit:
        raise too_big(str(info.file_size))
    try:
        with archive.open(info) as member:
            data = member.read(limit + 1)  # zipfile stops at the declared size and checks the CRC there
    except Exception as e:  # BadZipFile (bad CRC), zlib.error, EOFError, NotImplementedError (compression),
        # RuntimeError (encrypted), ... on a damaged member
        raise ValueError(f"{zip_path}: member {name!r} is damaged or unreadable ({type(e).__name__}: "
                         f"{_one_line(e)})") from None
    if len(data) > limit:
        raise too_big(f"more than {limit}")
    return data


def _members(names: list[str]) -> str:
    shown = ", ".join(_show(n) for n in sorted(names)[:8])
    return f"{shown}, and {len(names) - 8} more" if len(names) > 8 else shown or "none"


def _read_config_file(path: Path) -> bytes:
    """The bytes of a config file, refused unread if it is not a regular file or holds more than
    ``MAX_CONFIG_BYTES`` (opened without blocking, so a FIFO put in its place cannot stall the reader)."""
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
    except FileNotFoundError:
        raise FileNotFoundError(f"{path}: no such file") from None
    except (OSError, ValueError) as e:  # ValueError: a NUL character in the name
        raise ValueError(f"{path}: cannot be read ({getattr(e, 'strerror', None) or e})") from None
    mode = os.fstat(fd).st_mode
    if not stat.S_ISREG(mode):
        os.close(fd)
        if stat.S_ISDIR(mode):
            raise ValueError(f"{path}: is a folder, not a config file")
        raise ValueError(f"{path}: not a regular file, so not a config file")
    with open(fd, "rb") as f:
        try:
            text = f.read(MAX_CONFIG_BYTES + 1)
        except OSError as e:
            raise ValueError(f"{path}: cannot be read ({e.strerror or e})") from None
    if len(text) > MAX_CONFIG_BYTES:
        raise ValueError(f"{path}: more than the {_size(MAX_CONFIG_BYTES)} a config file may take")
    return text


def _config_text(archive: zipfile.ZipFile, zip_path: Path) -> tuple[bytes, str]:
    """The config's bytes and where they come from: the zip's member, else ``config.yaml`` beside the zip."""
    if CONFIG_MEMBER in archive.namelist():
        return _read_member(archive, CONFIG_MEMBER, MAX_CONFIG_BYTES, zip_path), f"{zip_path}:{CONFIG_MEMBER}"
    fallback = zip_path.parent / FALLBACK_CONFIG
    if not fallback.is_file():
        raise ValueError(
            f"{zip_path}: no run config found: the zip has no {CONFIG_MEMBER!r} member and there is no "
            f"{FALLBACK_CONFIG} beside it; a zip saved by plain model.save() (or PCDQN.save()) does not record "
            f"the environment it was trained on: pass the config with --config FILE (config= in Python: the run's "
            f"{FALLBACK_CONFIG} or a grid file), put the run's {FALLBACK_CONFIG} beside it, or save with "
            "sb3_pcdqn.experiments.runner.save_model"
        )
    return _read_config_file(fallback), str(fallback)


def _load_yaml(text: bytes, source: str) -> Any:
    try:
        return yaml.safe_load(text)
    except Exception as e:  # YAMLError, and ValueError (a bad date), RecursionError (deep nesting), ...
        raise ValueError(f"{source}: not valid YAML ({_one_line(e)})") from None


def _parse_config(text: bytes, source: str) -> tuple[dict[str, Any], MinefieldConfig, dict[str, Any]]:
    """The config (``yaml.safe_load``), checked; with the task it describes and the network kwargs."""
    return _check_config(_load_yaml(text, source), source)


def _check_config(config: Any, source: str) -> tuple[dict[str, Any], MinefieldConfig, dict[str, Any]]:
    """A run config as read from YAML, checked; with the task it describes and the network kwargs."""
    if not isinstance(config, dict):
        raise ValueError(f"{source}: the run config must be a mapping, got {type(config).__name__}")
    unknown = [k for k in config if k not in _RUN_KEYS]
    if unknown:
        raise ConfigError(f"unknown key(s) {_show(unknown)}; a run config holds {', '.join(_RUN_KEYS)}", source)
    learner = config.get("learner")
    if learner not in LEARNERS:
        raise ConfigError(f"must be one of {', '.join(LEARNERS)} (the learners this package evaluates), "
                          f"got {_show(learner)}", source, "learner")
    task = _task(config.get("env"), source)
    network = _network_kwargs(learner, config.get("algo"), source)
    train = _section(config.get("train"), source, "train")
    for key, value in train.items():
        _check_value(TRAIN_SCHEMA.get(key), key, value, source, "train", list(TRAIN_SCHEMA))
    return config, task, network


# ---------------------------------------------------------------------------- a config given by path
@dataclass(frozen=True)
class _GivenConfig:
    """A config given by path, read: the run config (as a mapping, checked later) and where it comes from."""

    config: Any
    source: str


def _given_config(path: str | os.PathLike[str], variant: str | None) -> _GivenConfig:
    """Read ``path``: a run config as it is, a grid file as the run of its one cell for ``variant``."""
    path = Path(path)
    data = _load_yaml(_read_config_file(path), str(path))
    if not isinstance(data, dict):
        raise ValueError(f"{path}: a config must be a mapping (a run's {FALLBACK_CONFIG} or a grid file), "
                         f"got {type(data).__name__}")
    if any(k in data for k in _RUN_ONLY_KEYS):  # a run config
        cell = data.get("cell")
        own = cell.get("variant") if isinstance(cell, dict) else None
        if variant is not None and variant != own:
            raise ValueError(f"{path}: a run config (it holds {', '.join(k for k in _RUN_ONLY_KEYS if k in data)}), "
                             f"of variant {_show(own)}: variant {_show(variant)} picks a variant of a grid file only")
        return _GivenConfig(data, str(path))
    return _grid_run(path, data, variant)


def _grid_size(data: dict[Any, Any]) -> int:
    """How many runs a grid mapping (as safe-loaded) names, counted from its axes without expanding them."""
    grid = data.get("grid")
    axes: dict[Any, Any] = grid if isinstance(grid, dict) else {}
    lengths = [len(values) for values in axes.values() if isinstance(values, list)]
    variants = data.get("variants")
    if "variant" not in axes and isinstance(variants, dict):
        lengths.append(len(variants))
    n = 1
    for length in lengths:
        n = min(n * max(1, length), _MANY_RUNS)
    return n


def _grid_run(path: Path, data: dict[Any, Any], variant: str | None) -> _GivenConfig:
    """The resolved run of the one cell ``variant`` names in the grid file ``path`` (``data``: its mapping)."""
    size = _grid_size(data)
    if size > MAX_GRID_RUNS:
        named = size if size < _MANY_RUNS else f"{_MANY_RUNS} or more"
        raise ValueError(f"{path}: the grid names {named} runs, more than the {MAX_GRID_RUNS} a grid file given as "
                         f"the config may name; pass the run's {FALLBACK_CONFIG} instead")
    runs = load_grid(path).runs()
    variants = list(dict.fromkeys(r.cell["variant"] for r in runs))
    chosen = variant if variant is not None else variants[0]
    if chosen not in variants:
        raise ValueError(f"{path}: no variant {_show(chosen)} in the grid; its variants: {', '.join(variants)}")
    cells: dict[str, RunConfig] = {}
    for run in runs:
        if run.cell["variant"] == chosen:
            cells.setdefault(repr(run.cell), run)  # runs of one cell differ in their seed only
    if len(cells) > 1:
        names = "; ".join(" ".join(f"{k}={_show(v)}" for k, v in run.cell.items() if k != "variant")
                          for run in list(cells.values())[:4])
        more = f"; and {len(cells) - 4} more" if len(cells) > 4 else ""
        raise ValueError(_one_line(
            f"{path}: variant {chosen!r} names {len(cells)} cells of the grid ({names}{more}); evaluation takes "
            f"the config of one: pass the {FALLBACK_CONFIG} of the run that saved the zip, or a grid file in "
            "which the variant names one cell", limit=600))
    run = next(iter(cells.values()))
    return _GivenConfig(run.to_dict(), f"{path} (variant {chosen})")


def _given(config: str | os.PathLike[str] | None, variant: str | None) -> _GivenConfig | None:
    if config is None:
        if variant is not None:
            raise ValueError(f"variant {_show(variant)} picks a variant of a grid file given as the config "
                             "(config=, --config FILE); no config was given")
        return None
    return _given_config(config, variant)


def _section(value: Any, source: str, name: str) -> dict[Any, Any]:
    if value is None:
        return {}
    if not isinstance(value, dict):
        raise ConfigError(f"must be a mapping, got {_show(value)}", source, name)
    return value


def _check_value(schema: tuple[Callable[[Any], Any], str] | None, key: Any, value: Any, source: str, section: str,
                 known: list[str]) -> Any:
    """``value`` through a config schema check (see :mod:`sb3_pcdqn.experiments.config`); None: unknown key."""
    where = f"{section}.{_name(key)}"
    if schema is None:
        raise ConfigError(f"unknown key; known: {', '.join(known)}", source, where)
    check, text = schema
    try:
        return check(value)
    except ValueError:
        raise ConfigError(f"must be {text}, got {_show(value)}", source, where) from None


def _task(env: Any, source: str) -> MinefieldConfig:
    if not isinstance(env, dict):
        raise ConfigError(f"must be a mapping of minefield knobs, got {_show(env)}", source, "env")
    for key, value in env.items():
        if not isinstance(key, str):
            raise ConfigError(f"knob names are strings, got {_show(key)}", source, "env")
        if not isinstance(value, (str, int, float)) or len(str(value)) > 100:  # no lists, maps, or long texts
            raise ConfigError(f"not a minefield knob value: {_show(value)}", source, f"env.{_name(key)}")
    try:
        return MinefieldConfig.from_kwargs(**env)
    except (TypeError, ValueError) as e:
        raise ConfigError(f"not a valid minefield: {_one_line(e)}", source, "env") from None


def _network_kwargs(learner: str, algo: Any, source: str) -> dict[str, Any]:
    """The policy constructor's network kwargs for the config's learner, defaults filled in.

    Every ``algo`` key is checked as a grid file's (:data:`~sb3_pcdqn.experiments.config.ALGO_SCHEMA`);
    ``algo.policy_kwargs`` may repeat the network keys, and wins.
    """
    algo = _section(algo, source, "algo")
    policy_kwargs = _section(algo.get("policy_kwargs"), source, "algo.policy_kwargs")
    values: dict[str, Any] = {}
    for key, value in algo.items():
        if key != "policy_kwargs":
            values[key] = _check_algo_value(learner, key, value, source, "algo", [*ALGO_SCHEMA, "policy_kwargs"])
    for key, value in policy_kwargs.items():
        values[key] = _check_algo_value(learner, key, value, source, "algo.policy_kwargs", list(_NETWORK_KEYS))
    kwargs: dict[str, Any] = {"net_arch": list(values.get("net_arch", _DEFAULT_NET_ARCH))}
    if learner == "pcdqn":
        kwargs["dueling"] = values.get("dueling", True)
        kwargs["dueling_net_arch"] = list(values.get("dueling_net_arch", []))
    elif learner == "qrdqn":
        kwargs["n_quantiles"] = values.get("n_quantiles", _DEFAULT_N_QUANTILES)
    return kwargs


def _check_algo_value(learner: str, key: Any, value: Any, source: str, section: str, known: list[str]) -> Any:
    schema = ALGO_SCHEMA.get(key) if key in known else None
    checked = _check_value(schema[0] if schema else None, key, value, source, section, known)
    if schema and learner not in schema[1]:
        raise ConfigError(f"does not apply to learner {learner!r} (it applies to {', '.join(schema[1])})",
                          source, f"{section}.{key}")
    return checked


def _load_state(raw: bytes, zip_path: Path) -> dict[str, th.Tensor]:
    """``policy.pth`` as a state dict, by ``torch.load(weights_only=True)`` (never unpickles code)."""
    where = f"{zip_path}: {POLICY_MEMBER!r}"
    try:
        with warnings.catch_warnings():  # e.g. a pickle protocol torch did not write: the error says enough
            warnings.simplefilter("ignore")
            state = th.load(io.BytesIO(raw), map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as e:
        found = re.search(r"WeightsUnpickler error:\s*(.+?)(?:\.\s|\n\n|$)", str(e), flags=re.S)
        detail = _one_line(found.group(1) if found else e, limit=160)
        if not re.match(r"Unsupported global|Trying to call reduce", detail):  # not a pickle, or a broken one
            raise ValueError(f"{where} is not a PyTorch file, or a damaged one ({detail})") from None
        raise ValueError(
            f"{where} is not a plain tensor file: torch.load(weights_only=True) refused it ({detail}); it holds "
            "Python objects other than tensors, or is damaged: nothing in it is unpickled here, and SB3's own "
            "loader (--trust) refuses it too"
        ) from None
    except Exception as e:  # RuntimeError, EOFError, KeyError, ... on a damaged or foreign file
        raise ValueError(f"{where} is not a PyTorch file, or a damaged one ({type(e).__name__}: "
                         f"{_one_line(e)})") from None
    if not isinstance(state, Mapping) or not state:
        held = "an empty mapping" if isinstance(state, Mapping) else type(state).__name__
        raise ValueError(f"{where} does not hold a state dict of tensors (it holds {held})")
    for key, value in state.items():
        if not isinstance(key, str) or not isinstance(value, th.Tensor) or value.layout != th.strided:
            raise ValueError(f"{where} does not hold a state dict of dense tensors ({_show(key)}: "
                             f"{type(value).__name__})")
    return dict(state)


def _read_saved(zip_path: Path, config: str | os.PathLike[str] | None = None,
                variant: str | None = None) -> _SavedModel:
    """Read and check the zip, in this order: the file, the zip, a policy member, the config (``config``
    if given, else the zip's own), the weights."""
    with _archive(zip_path) as archive:
        names = archive.namelist()
        if POLICY_MEMBER not in names:
            start = min((info.header_offset for info in archive.infolist()), default=0)
            if start > 0:  # zipfile found a zip inside the file, e.g. the torch archive of a truncated model
                raise ValueError(f"{zip_path}: not a zip file, or a corrupted one (the only zip directory found "
                                 f"is of a zip starting at byte {start}: the file is truncated or damaged)")
            raise ValueError(f"{zip_path}: not an SB3 model zip (no {POLICY_MEMBER!r} member; members: "
                             f"{_members(names)})")
        given = _given(config, variant)
        if given is None:
            text, source = _config_text(archive, zip_path)
            checked = _parse_config(text, source)
        else:
            source = given.source
            checked = _check_config(given.config, source)
        raw = _read_member(archive, POLICY_MEMBER, MAX_POLICY_BYTES, zip_path)
    run_config, task, network = checked
    return _SavedModel(run_config, source, task, network, _load_state(raw, zip_path))


def read_run_config(zip_path: str | os.PathLike[str], config: str | os.PathLike[str] | None = None,
                    variant: str | None = None) -> dict[str, Any]:
    """The run config a model is evaluated with: ``config`` if given, else the zip's ``sb3_pcdqn.yaml``,
    else ``config.yaml`` beside it (see the module docstring).

    Read with ``yaml.safe_load`` and checked: the keys of a run config only, a known ``learner``, valid
    ``env`` knobs, ``algo`` and ``train`` keys as a grid file takes them.

    :param config: a run's ``config.yaml`` or a grid file, for a zip saved by ``PCDQN.save()``; it wins
        over the zip's own config.
    :param variant: the grid file's variant (default: its first); it must name exactly one cell.
    :raises ValueError: the file is not a (readable) zip, no config exists, or the config is malformed.
    :raises FileNotFoundError: there is no such file (the zip, or ``config``).
    """
    zip_path = Path(zip_path)
    with _archive(zip_path) as archive:
        given = _given(config, variant)
        if given is not None:
            return _check_config(given.config, given.source)[0]
        text, source = _config_text(archive, zip_path)
    return _parse_config(text, source)[0]


# ---------------------------------------------------------------------------- the network
def _build_policy(learner: str, observation_space: spaces.Space, action_space: spaces.Discrete,
                  kwargs: dict[str, Any]) -> BasePolicy:
    lr_schedule: Callable[[float], float] = lambda _: 0.0  # noqa: E731 (no optimizer steps are taken)
    if learner == "pcdqn":
        from sb3_pcdqn.dqn.policies import DuelingDQNPolicy

        return DuelingDQNPolicy(observation_space, action_space, lr_schedule=lr_schedule, **kwargs)
    if learner == "sb3_dqn":
        from stable_baselines3.dqn.policies import DQNPolicy

        return DQNPolicy(observation_space, action_space, lr_schedule=lr_schedule, **kwargs)
    from sb3_contrib.qrdqn.policies import QRDQNPolicy

    return QRDQNPolicy(observation_space, action_space, lr_schedule=lr_schedule, **kwargs)


def _learner_class(learner: str) -> Any:
    if learner == "pcdqn":
        from sb3_pcdqn.dqn.pcdqn import PCDQN

        return PCDQN
    if learner == "sb3_dqn":
        from stable_baselines3 import DQN

        return DQN
    from sb3_contrib import QRDQN

    return QRDQN


# ---------------------------------------------------------------------------- checks
def _check_env(task: MinefieldConfig, env: Any, zip_path: Path) -> None:
    """The env's spaces must be the ones the saved config's env knobs give."""
    obs_space, act_space = env.observation_space, env.action_space
    if not isinstance(obs_space, spaces.Box) or len(obs_space.shape) != 1:
        raise ValueError(f"{zip_path}: expected a flat Box observation space, the env has {obs_space}")
    if not isinstance(act_space, spaces.Discrete):
        raise ValueError(f"{zip_path}: expected a Discrete action space, the env has {act_space}")
    if obs_space.shape[0] != task.obs_dim or int(act_space.n) != task.n_actions:
        raise ValueError(
            f"{zip_path}: the env does not match the saved config's env: the env has observations of size "
            f"{obs_space.shape[0]} and {int(act_space.n)} actions, the config's env (n_agents="
            f"{task.n_agents}, id_encoding={task.id_encoding!r}, actions={task.actions!r}) has "
            f"{task.obs_dim} and {task.n_actions}"
        )


def _check_input_size(state: Mapping[str, th.Tensor], task: MinefieldConfig, zip_path: Path) -> None:
    """The first layer of the saved weights must take the observation size of the config's env."""
    first = next(((k, v) for k, v in state.items() if v.ndim == 2), None)
    if first is not None and first[1].shape[1] != task.obs_dim:
        raise ValueError(
            f"{zip_path}: observation size mismatch: the saved weights take observations of size "
            f"{first[1].shape[1]} (layer {_show(first[0])}), the environment built from the config gives "
            f"{task.obs_dim}; was the config changed (n_agents, id_encoding), or does the config belong to another run?"
        )


def _family(state: Mapping[str, th.Tensor]) -> tuple[str | None, str] | None:
    """Which kind of network the saved weights are of, from their names: (learner, description), or None."""
    for pattern, learner, family in _FAMILIES:
        if all(re.match(pattern, k) for k in state):
            return learner, family
    return None


def _check_capacity(saved: _SavedModel, zip_path: Path) -> None:
    """Refuse, before building it, a configured network larger than the saved weights could fill.

    The count is a lower bound of the network's weights (the layer chain from the observation to the
    outputs); the saved numbers are counted by storage, so views cannot inflate them.
    """
    task, kwargs = saved.task, saved.network
    widths = [task.obs_dim, *kwargs["net_arch"]]
    if kwargs.get("dueling"):
        widths += kwargs["dueling_net_arch"]
    widths.append(task.n_actions * kwargs.get("n_quantiles", 1))
    needed = sum(a * b for a, b in zip(widths, widths[1:]))
    storages = {}
    for v in saved.state.values():
        storage = v.untyped_storage()
        storages[(storage.data_ptr(), storage.nbytes())] = storage.nbytes() // max(1, v.element_size())
    held, matrices = sum(storages.values()), sum(v.ndim == 2 for v in saved.state.values())
    if needed > held or len(widths) - 1 > matrices:
        raise _misfit(saved, zip_path, f"it has at least {needed} weights in {len(widths) - 1} layers, "
                                       f"{POLICY_MEMBER!r} holds {held} numbers in {matrices} matrices")


def _misfit(saved: _SavedModel, zip_path: Path, problem: str) -> ValueError:
    """The error for weights that do not fit the configured network, with a hint at what they are."""
    learner, task = saved.config["learner"], saved.task
    family = _family(saved.state)
    hint = f"; they look like the weights of {family[1]}" if family and family[0] != learner else ""
    return ValueError(f"{zip_path}: the saved weights do not fit the {learner} network built from {saved.source} "
                      f"({saved.network}, observations of size {task.obs_dim}, {task.n_actions} actions): "
                      f"{problem}{hint}")


def _load_weights(policy: BasePolicy, saved: _SavedModel, zip_path: Path) -> None:
    state = saved.state
    expected = policy.state_dict()
    problems = [f"missing {k}" for k in expected if k not in state]
    problems += [f"unexpected {_show(k)}" for k in state if k not in expected]
    problems += [f"{k}: saved {tuple(state[k].shape)}, built {tuple(v.shape)}"
                 for k, v in expected.items() if k in state and state[k].shape != v.shape]
    problems += [f"{k}: saved {state[k].dtype}, built {v.dtype}" for k, v in expected.items()
                 if k in state and (state[k].is_floating_point() != v.is_floating_point() or state[k].is_complex())]
    if problems:
        more = f" (and {len(problems) - 4} more)" if len(problems) > 4 else ""
        raise _misfit(saved, zip_path, _one_line("; ".join(problems[:4]), limit=400) + more)
    try:
        policy.load_state_dict(state)
    except RuntimeError as e:
        raise _misfit(saved, zip_path, _one_line(e)) from None


def _disc_cells(radius: int) -> int:
    """Cells (dx, dy) with dx^2 + dy^2 <= radius^2: an agent's attractor candidates."""
    return sum(2 * math.isqrt(radius * radius - dy * dy) + 1 for dy in range(-radius, radius + 1))


def _network_cost(task: MinefieldConfig, kwargs: Mapping[str, Any]) -> tuple[int, int]:
    """(multiply-adds, widest layer output) of one forward pass of one observation through the network
    the config describes (the online network: trunk, then the Q head, the fused dueling head, or both
    dueling streams)."""
    trunk = [task.obs_dim, *kwargs["net_arch"]]
    out = task.n_actions * kwargs.get("n_quantiles", 1)
    heads = [[trunk[-1], out]]
    if kwargs.get("dueling") and kwargs.get("dueling_net_arch"):
        heads = [[trunk[-1], *kwargs["dueling_net_arch"], out], [trunk[-1], *kwargs["dueling_net_arch"], 1]]
    elif kwargs.get("dueling"):
        heads = [[trunk[-1], 1 + out]]
    macs = sum(a * b for chain in (trunk, *heads) for a, b in zip(chain, chain[1:]))
    return macs, max(w for chain in (trunk, *heads) for w in chain)


def _check_n_worlds(n_worlds: Any, saved: _SavedModel) -> int:
    """``n_worlds`` as an int, once the evaluation it makes is within the bounds of the module docstring."""
    if isinstance(n_worlds, bool) or not isinstance(n_worlds, (int, np.integer)) or n_worlds < 1:
        raise ValueError(f"n_worlds must be a positive integer, got {_show(n_worlds)}")
    task, n_worlds = saved.task, int(n_worlds)
    cells, slots = n_worlds * task.size * task.size, n_worlds * task.n_agents
    if cells > MAX_CELLS or slots > MAX_SLOTS:
        raise ConfigError(
            f"{n_worlds} worlds of {task.size}x{task.size} cells and {task.n_agents} agents make {cells} cells and "
            f"{slots} agents, more than an evaluation builds ({MAX_CELLS} cells, {MAX_SLOTS} agents); pass fewer "
            "worlds (n_worlds), or is the config damaged?", saved.source, "env")
    sensed = 8 * task.sense_range + (_disc_cells(task.sense_range) if task.pheromone else 0)
    if slots * sensed > MAX_STEP_SENSE:
        disc = " and the attractor disc" if task.pheromone else ""
        raise ConfigError(
            f"{slots} agents ({n_worlds} worlds of {task.n_agents}) each sensing {sensed} cells a step (8 sonar rays"
            f"{disc} of sense_range {task.sense_range}) make {slots * sensed} cells a step, more than an evaluation "
            f"senses ({MAX_STEP_SENSE}); pass fewer worlds (n_worlds), or is the config damaged?", saved.source, "env")
    macs, widest = _network_cost(task, saved.network)
    if slots * macs > MAX_STEP_MACS or slots * widest > MAX_STEP_UNITS:
        raise ConfigError(
            f"one step of {slots} agents ({n_worlds} worlds of {task.n_agents}) through the {saved.config['learner']} "
            f"network {_show(saved.network)} takes {slots * macs} multiply-adds and a layer of {slots * widest} "
            f"numbers, more than an evaluation computes ({MAX_STEP_MACS} multiply-adds, {MAX_STEP_UNITS} numbers); "
            "pass fewer worlds (n_worlds), or is the config damaged?", saved.source, "algo")
    return n_worlds


def _policy(saved: _SavedModel, env: Any, trust: bool, zip_path: Path) -> BasePolicy:
    """The checked weights in the network the config describes; or, with ``trust``, the learner's own load."""
    learner = saved.config["learner"]
    _check_env(saved.task, env, zip_path)
    _check_input_size(saved.state, saved.task, zip_path)
    _check_capacity(saved, zip_path)
    policy = _build_policy(learner, env.observation_space, env.action_space, saved.network)
    _load_weights(policy, saved, zip_path)
    if trust:
        cls = _learner_class(learner)
        try:
            policy = cls.load(zip_path, env=env, device="cpu").policy
        except Exception as e:  # the file passed every check above: report what SB3's loader says
            raise ValueError(f"{zip_path}: {cls.__name__}.load (--trust) failed: {type(e).__name__}: "
                             f"{_one_line(e)}") from None
    policy.set_training_mode(False)
    return policy


# ---------------------------------------------------------------------------- public API
def load_policy(zip_path: str | os.PathLike[str], env: Any, trust: bool = False,
                config: str | os.PathLike[str] | None = None, variant: str | None = None) -> BasePolicy:
    """The greedy policy of a saved model, on the CPU in evaluation mode.

    :param zip_path: a model zip written by the runner, or by ``PCDQN.save()`` with ``config`` (see the
        module docstring).
    :param env: the env it will act in (its spaces must be those of the config's env).
    :param trust: False (default): build the network from the YAML config and read only the tensors of
        ``policy.pth`` (``torch.load(weights_only=True)``); nothing in the zip is unpickled, so a
        crafted zip cannot run code. True: after the same checks, load through the learner's own
        ``load`` (``PCDQN``, ``stable_baselines3.DQN``, ``sb3_contrib.QRDQN``), which **unpickles the
        zip's ``data`` member and can run arbitrary code**: only for zips from a trusted source.
    :param config: a run's ``config.yaml`` or a grid file to build the network and env from; it wins
        over the zip's own config (needed for a zip saved by ``PCDQN.save()``, which has none).
    :param variant: with a grid file as ``config``: its variant (default: the file's first), which must
        name exactly one cell of the grid.
    :return: an SB3 policy; ``predict(obs, deterministic=True)`` gives one action per row of ``obs``.
    :raises ValueError: not a zip or corrupted, not an SB3 model zip, no run config or a malformed one,
        weights that do not fit the configured network, or an env whose spaces differ from the config's
        or the weights'. Each message is one line naming the file.
    :raises FileNotFoundError: there is no such file (the zip, or ``config``).
    """
    zip_path = Path(zip_path)
    return _policy(_read_saved(zip_path, config, variant), env, trust, zip_path)


def evaluate(zip_path: str | os.PathLike[str], trials: int, seed: int | None,
             csv_path: str | os.PathLike[str] | None = None, gif_path: str | os.PathLike[str] | None = None,
             trust: bool = False, n_worlds: int | None = None, config: str | os.PathLike[str] | None = None,
             variant: str | None = None) -> dict[str, Any]:
    """Greedy trials of a saved model on the env its config describes.

    :param zip_path: the model zip (see the module docstring for its config and how it is read).
    :param trials: trials to run (world-episodes, over all worlds).
    :param seed: keys the worlds; one seed replays the same trials (None: a fresh one, drawn here).
    :param csv_path: if given, one row per trial (the runner's ``trials.csv`` layout, ``team_return``
        to 6 decimals), written atomically; ``trial`` numbers the trials over all worlds in the order
        they finished, from 0.
    :param gif_path: if given, an animated GIF of the first (up to 3) evaluated trials of world 0 (of the
        first trial's world when none of world 0 is among them): the field, the pheromone level, agents
        and their paths, 4 frames a second, each frame captioned with the trial's ``trial`` number of
        the CSV, its world and the step. The trials are replayed in an env of as many worlds as the
        evaluation's, so they are the evaluation's own. At most 600 frames are drawn (fewer for large
        fields); a trial cut short there is not listed in ``"gif"``.
    :param trust: see :func:`load_policy`; True unpickles the zip and can run arbitrary code.
    :param n_worlds: worlds stepped together (default: the config's ``train.n_worlds``, else 1).
    :param config: a run's ``config.yaml`` or a grid file; it wins over the zip's own config (see
        :func:`load_policy`).
    :param variant: with a grid file as ``config``: its variant (see :func:`load_policy`).
    :return: ``{"rates": {outcome: share of agents}, "records": [trial record, ...]}``, and with
        ``gif_path`` ``"gif"``: the trials drawn to their end, ``[{"trial", "world", "outcomes"}, ...]``
        (``trial`` and ``outcomes`` as in their records).
    :raises ValueError: as :func:`load_policy`, and for a config beyond the bounds of the module docstring.
    :raises FileNotFoundError: there is no such file.
    """
    zip_path = Path(zip_path)
    saved = _read_saved(zip_path, config, variant)
    n_worlds = _check_n_worlds(n_worlds or (saved.config.get("train") or {}).get("n_worlds") or 1, saved)
    if seed is None:  # drawn here, so that the GIF's replay meets the same worlds
        seed = secrets.randbits(63)
    try:
        env = make_minefield_vec_env(n_worlds=n_worlds, seed=seed, **saved.config["env"])
    except ValueError as e:  # a field too crowded to lay out
        raise ConfigError(_one_line(e), saved.source, "env") from None
    policy = _policy(saved, env, trust, zip_path)
    records = run_trials(policy, env, trials, seed=seed)
    result: dict[str, Any] = {"rates": outcome_rates(records), "records": records}
    if csv_path is not None:
        Path(csv_path).parent.mkdir(parents=True, exist_ok=True)
        write_atomic(Path(csv_path), trials_csv(records))
    if gif_path is not None:
        result["gif"] = _write_gif(policy, saved.config, seed, n_worlds, records, Path(gif_path))
    return result


# ---------------------------------------------------------------------------- outputs
class _Film:
    """The frames of one world of a VecEnv: the field, the paths of its agents, a caption."""

    def __init__(self, env: Any, world: int) -> None:
        self.sim, self.world, S = env.sim, world, env.config.size
        self.cell = c = max(2, min(_GIF_CELL, _GIF_MAX_SIDE // S))
        self.size = (S * c, S * c)
        self.max_frames = max(2, min(_GIF_MAX_FRAMES, _GIF_MAX_PIXELS // (S * c * (S * c + _GIF_BANNER))))
        self.frames: list[Any] = []
        self.durations: list[int] = []
        self.n_agents = env.n_agents
        self.start_trial()

    @property
    def full(self) -> bool:
        return len(self.frames) >= self.max_frames

    def start_trial(self) -> None:
        """Clear the paths: the next frame is the first of a trial."""
        from PIL import Image, ImageDraw

        self.overlay = Image.new("RGBA", self.size, (0, 0, 0, 0))  # paths and crash marks of this trial
        self.pen = ImageDraw.Draw(self.overlay)
        self.last: list[tuple[int, int] | None] = [None] * self.n_agents
        self.marked: set[int] = set()

    def _centre(self, xy: tuple[int, int]) -> tuple[float, float]:
        c, S = self.cell, self.sim.config.size
        return xy[0] * c + (c - 1) / 2, (S - 1 - xy[1]) * c + (c - 1) / 2

    def draw(self, caption: str, moved: np.ndarray, duration: int = _GIF_FRAME_MS) -> None:
        """The frame of the world as it is; ``moved``: its agents that were on the field before this
        step (their paths extend to their cells; those that hit a mine or collided get an x there)."""
        from PIL import Image, ImageDraw

        core, w, c = self.sim.core, self.world, self.cell
        for k in np.flatnonzero(moved).tolist():
            xy = (int(core.x[w, k]), int(core.y[w, k]))
            colour = (*(int(v) for v in _AGENTS[k % len(_AGENTS)]), 255)
            before = self.last[k]
            if before is not None:
                self.pen.line([self._centre(before), self._centre(xy)], fill=colour, width=max(2, c // 8))
            self.last[k] = xy
            if int(core.outcome[w, k]) in _CRASHES and k not in self.marked:
                (x0, y0), r = self._centre(xy), c * 0.35
                self.pen.line([(x0 - r, y0 - r), (x0 + r, y0 + r)], fill=colour, width=3)
                self.pen.line([(x0 - r, y0 + r), (x0 + r, y0 - r)], fill=colour, width=3)
                self.marked.add(k)
        field = Image.fromarray(render_world(self.sim, w, cell=c)).convert("RGBA")
        img = Image.alpha_composite(field, self.overlay).convert("RGB")
        framed = Image.new("RGB", (img.width, img.height + _GIF_BANNER), (255, 255, 255))
        framed.paste(img, (0, _GIF_BANNER))
        ImageDraw.Draw(framed).text((3, 1), caption, fill=(0, 0, 0))
        self.frames.append(framed)
        self.durations.append(duration)

    def gif(self) -> bytes:
        out = io.BytesIO()
        self.frames[0].save(out, format="GIF", save_all=True, append_images=self.frames[1:],
                            duration=self.durations, loop=0)
        return out.getvalue()


def _write_gif(policy: BasePolicy, config: Mapping[str, Any], seed: int, n_worlds: int,
               records: list[dict[str, Any]], path: Path) -> list[dict[str, Any]]:
    """Animate the first (up to 3) trials of one world among ``records`` (those of the evaluation with
    ``seed`` and ``n_worlds``), replayed in an env of ``n_worlds`` worlds; return the trials drawn to
    their end, ``{"trial", "world", "outcomes"}`` each, as the replay's records give them.

    The replay steps the VecEnv as :func:`sb3_pcdqn.evaluation.run_trials` does (the same batches, so
    the same greedy actions); the world's last state of each trial is drawn just before the VecEnv
    restarts it. A replay that does not meet the evaluation's records is a ``RuntimeError``.
    """
    world = 0 if any(r["world"] == 0 for r in records) else int(records[0]["world"])
    wanted = [r for r in records if r["world"] == world][:_GIF_TRIALS]  # its first trials: world_trial 0, 1, ..
    env = make_minefield_vec_env(n_worlds=n_worlds, seed=seed, **config["env"])
    sim, film = env.sim, _Film(env, world)
    drawn: list[dict[str, Any]] = []
    step, moved, ended = 0, sim.core.active[world].copy(), False

    def caption() -> str:
        return f"trial {wanted[len(drawn)]['index']}  world {world}  step {step}"

    restart = sim.next_trial

    def next_trial(worlds: np.ndarray) -> np.ndarray:  # the VecEnv restarts the worlds whose trial ended
        nonlocal ended
        if world in np.asarray(worlds).tolist():
            film.draw(caption(), moved, _GIF_TRIAL_END_MS)
            ended = True
        return restart(worlds)

    sim.next_trial = next_trial  # type: ignore[method-assign]
    obs = np.asarray(env.reset(seed=seed))
    film.draw(caption(), moved)
    while len(drawn) < len(wanted) and not film.full:
        step, moved, ended = step + 1, sim.core.active[world].copy(), False
        actions, _ = policy.predict(obs, deterministic=True)
        step_obs, _, _, infos = env.step(actions)
        obs = np.asarray(step_obs)
        if not ended:
            film.draw(caption(), moved)
            continue
        record, expected = infos[world * env.n_agents]["trial"], wanted[len(drawn)]
        if (record["index"], record["outcomes"]) != (expected["index"], expected["outcomes"]):
            raise RuntimeError(f"the GIF's replay of trial {expected['index']} (world {world}) ended as trial "
                               f"{record['index']} with outcomes {record['outcomes']}, the evaluation's with "
                               f"{expected['outcomes']}: the rollout is not reproducible")
        drawn.append({"trial": record["index"], "world": world, "outcomes": record["outcomes"]})
        step = 0
        if len(drawn) < len(wanted) and not film.full:
            film.start_trial()
            film.draw(caption(), sim.core.active[world])
    path.parent.mkdir(parents=True, exist_ok=True)
    write_atomic(path, film.gif())
    return drawn
