"""Reading a saved model zip safely: its file, its members, its run config (read and checked) and its
weights, nothing unpickled. :mod:`.evaluate` checks the weights against the env and the network.

**The config.** A zip written by the runner holds its run's config as the member ``sb3_pcdqn.yaml``;
a zip without it takes ``config.yaml`` beside it (the run folder's). A zip saved by ``PCDQN.save`` (or
SB3's ``save``) records neither: its config is given by path (``config=``, ``sb3-pcdqn evaluate
--config FILE``), either a run config (a run folder's ``config.yaml``: it holds ``learner``,
``run_id``, ``cell`` or ``seed``) or a grid file (any other mapping, read by
:func:`~sb3_pcdqn.experiments.schema.grid_file.load_grid`), whose ``variant`` (default: the file's first)
must name exactly one cell (its runs differ in ``seed`` only); that cell's run is the config. A grid
naming more than :data:`MAX_GRID_RUNS` runs is refused before it is expanded. **A config given by
path wins over the zip's own member**, which is then never opened. Every config is read at most
:data:`MAX_CONFIG_BYTES` (a file that is not a regular file, or larger, is refused unread), refused
when nested too deep, when its aliases expand too far or when it repeats a key (:mod:`.yaml_reader`'s
checks), loaded by ``yaml.safe_load`` and checked as a grid's run is.

**Nothing is unpickled.** An SB3 zip's ``data`` member stores objects (schedules, spaces, the policy
class, ...) as cloudpickle, and unpickling runs whatever code the file's author put there. Exactly two
members are read (one, when a config is given by path): ``sb3_pcdqn.yaml``, as above, and
``policy.pth``, at most the bytes the config's network can fill (:data:`MAX_POLICY_BYTES`; checked on
the declared size before it is read and again as it is read), by ``torch.load(..., weights_only=True)``,
which accepts only tensors and plain containers; weights that are NaN or infinite are refused. No
member is ever extracted to disk. Anything wrong with a file is a
``ValueError`` (a missing file: ``FileNotFoundError``) whose message is one line naming the file.
"""

from __future__ import annotations

import dataclasses
import io
import os
import pickle
import re
import stat
import warnings
import zipfile
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch as th

from sb3_pcdqn.envs.config import MinefieldConfig
from sb3_pcdqn.errors import ConfigError, SettingError
from sb3_pcdqn.experiments.folders.run_folder import CONFIG_FILE, CONFIG_MEMBER
from sb3_pcdqn.experiments.schema.config import RunConfig, RunSpec, resolve_run
from sb3_pcdqn.experiments.schema.grid_file import MAX_RUNS, TOP_KEYS, count_runs, load_grid, runs_text
from sb3_pcdqn.experiments.schema.learners import LEARNERS, Learner, check_algo
from sb3_pcdqn.experiments.schema.network_size import saved_numbers
from sb3_pcdqn.experiments.schema.yaml_reader import dotted, flat, parse_yaml, read_config_bytes, show, size_text

FALLBACK_CONFIG = CONFIG_FILE
"""The run folder's config, read when the zip has no ``CONFIG_MEMBER`` (``sb3_pcdqn.yaml``)."""
FIXED_RULE_MEMBERS = {"planner.json": "planner", "scripted.json": "scripted"}
"""The member a fixed-rule baseline's zip holds instead of a network (``sb3_pcdqn/baselines/fixed.py``)."""
POLICY_MEMBER = "policy.pth"
"""The zip member holding the policy's state dict (online and target networks)."""
MAX_CONFIG_BYTES = 1 << 18
"""Largest config read (256 KiB; a run config takes about 1 KiB, and the safe YAML parser, pure Python,
may take seconds on a crafted text of this size)."""
MAX_POLICY_BYTES = 1 << 30
"""Largest ``policy.pth`` read (1 GiB; a [256] network for 64 agents takes about 200 KiB). Below it, the
config sets the limit: 8 bytes for each number of the network it describes (:func:`saved_numbers`:
weights and biases of the online and the target network, float64 allowed) plus :data:`POLICY_SLACK`."""
POLICY_SLACK = 1 << 20
"""Bytes of a ``policy.pth`` beyond its numbers: the archive's records, names and alignment."""
MAX_GRID_RUNS = MAX_RUNS
"""Most runs a grid file given as ``config`` may name (it is expanded in full, about 0.1 ms a run)."""

_RUN_KEYS = tuple(f.name for f in dataclasses.fields(RunConfig))
_RUN_ONLY_KEYS = tuple(k for k in _RUN_KEYS if k not in TOP_KEYS)  # a mapping holding one is a run config

# ---------------------------------------------------------------------------- the zip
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
def open_archive(zip_path: Path) -> Iterator[zipfile.ZipFile]:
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
            raise ValueError(f"{zip_path}: not a zip file, or a corrupted one ({flat(e)})") from None
        with archive:
            yield archive


def _read_member(archive: zipfile.ZipFile, name: str, limit: int, zip_path: Path, why: str | None = None) -> bytes:
    """The bytes of member ``name``, refused unread if it declares more than ``limit`` bytes, and refused
    once ``limit`` bytes are read if it holds more (nothing larger is ever allocated). ``why``: the limit
    and what exceeding it means, for the message."""
    info = archive.getinfo(name)
    why = why or f"the {size_text(limit)} this reader accepts; the zip is damaged or not a model zip"

    def too_big(size: str) -> ValueError:
        return ValueError(f"{zip_path}: member {name!r} holds {size} bytes uncompressed, more than {why}")

    if info.file_size > limit:
        raise too_big(str(info.file_size))
    try:
        with archive.open(info) as member:
            data = member.read(limit + 1)  # zipfile stops at the declared size and checks the CRC there
    except Exception as e:  # BadZipFile (bad CRC), zlib.error, EOFError, NotImplementedError (compression),
        # RuntimeError (encrypted), ... on a damaged member
        raise ValueError(f"{zip_path}: member {name!r} is damaged or unreadable ({type(e).__name__}: "
                         f"{flat(e)})") from None
    if len(data) > limit:
        raise too_big(f"more than {limit}")
    return data


def _members(names: list[str]) -> str:
    shown = ", ".join(show(n) for n in sorted(names)[:8])
    return f"{shown}, and {len(names) - 8} more" if len(names) > 8 else shown or "none"


def _check_policy_member(archive: zipfile.ZipFile, zip_path: Path) -> None:
    names = archive.namelist()
    if POLICY_MEMBER not in names:
        start = min((info.header_offset for info in archive.infolist()), default=0)
        if start > 0:  # zipfile found a zip inside the file, e.g. the torch archive of a truncated model
            raise ValueError(f"{zip_path}: not a zip file, or a corrupted one (the only zip directory found "
                             f"is of a zip starting at byte {start}: the file is truncated or damaged)")
        for member, baseline in FIXED_RULE_MEMBERS.items():
            if member in names:
                raise ValueError(f"{zip_path}: the model.zip of the {baseline} baseline, which has no network (it "
                                 "learns nothing): there is nothing to evaluate; its run folder's trials.csv is its "
                                 "result")
        raise ValueError(f"{zip_path}: not an SB3 model zip (no {POLICY_MEMBER!r} member; members: "
                         f"{_members(names)})")


def _load_state(raw: bytes, zip_path: Path) -> dict[str, th.Tensor]:
    """``policy.pth`` as a state dict, by ``torch.load(weights_only=True)`` (never unpickles code)."""
    where = f"{zip_path}: {POLICY_MEMBER!r}"
    try:
        with warnings.catch_warnings():  # e.g. a pickle protocol torch did not write: the error says enough
            warnings.simplefilter("ignore")
            state = th.load(io.BytesIO(raw), map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as e:
        found = re.search(r"WeightsUnpickler error:\s*(.+?)(?:\.\s|\n\n|$)", str(e), flags=re.S)
        detail = flat(found.group(1) if found else e, limit=160)
        if not re.match(r"Unsupported global|Trying to call reduce", detail):  # not a pickle, or a broken one
            raise ValueError(f"{where} is not a PyTorch file, or a damaged one ({detail})") from None
        raise ValueError(
            f"{where} is not a plain tensor file: torch.load(weights_only=True) refused it ({detail}); it holds "
            "Python objects other than tensors, or is damaged: nothing in it is unpickled here, and SB3's own "
            "loader (--trust) refuses it too"
        ) from None
    except Exception as e:  # RuntimeError, EOFError, KeyError, ... on a damaged or foreign file
        raise ValueError(f"{where} is not a PyTorch file, or a damaged one ({type(e).__name__}: "
                         f"{flat(e)})") from None
    if not isinstance(state, Mapping) or not state:
        held = "an empty mapping" if isinstance(state, Mapping) else type(state).__name__
        raise ValueError(f"{where} does not hold a state dict of tensors (it holds {held})")
    for key, value in state.items():
        if not isinstance(key, str) or not isinstance(value, th.Tensor) or value.layout != th.strided:
            raise ValueError(f"{where} does not hold a state dict of dense tensors ({show(key)}: "
                             f"{type(value).__name__})")
    for key, value in state.items():
        if value.is_floating_point() or value.is_complex():
            bad = int(value.numel() - th.isfinite(value).sum())
            if bad:
                raise ValueError(f"{where} holds non-finite weights: {bad} of the {value.numel()} numbers of "
                                 f"{show(key)} are NaN or infinite (the run diverged, or the file is damaged); "
                                 "there is no policy to evaluate")
    return dict(state)


def _own_config(archive: zipfile.ZipFile, zip_path: Path) -> tuple[Any, str]:
    """The zip's own config as loaded, and where it comes from: its member, else ``config.yaml`` beside it."""
    if CONFIG_MEMBER in archive.namelist():
        source = f"{zip_path}:{CONFIG_MEMBER}"
        return parse_yaml(_read_member(archive, CONFIG_MEMBER, MAX_CONFIG_BYTES, zip_path), source), source
    fallback = zip_path.parent / FALLBACK_CONFIG
    if not fallback.is_file():
        raise ValueError(
            f"{zip_path}: no run config found: the zip has no {CONFIG_MEMBER!r} member and there is no "
            f"{FALLBACK_CONFIG} beside it; a zip saved by plain model.save() (or PCDQN.save()) does not record "
            f"the environment it was trained on: pass the config with --config FILE (config= in Python: the run's "
            f"{FALLBACK_CONFIG} or a grid file), put the run's {FALLBACK_CONFIG} beside it, or save with "
            "sb3_pcdqn.experiments.running.runner.save_model"
        )
    return parse_yaml(read_config_bytes(fallback, MAX_CONFIG_BYTES), str(fallback)), str(fallback)


# ---------------------------------------------------------------------------- a config given by path
def _given_config(path: str | os.PathLike[str] | None, variant: str | None) -> tuple[Any, str] | None:
    """The config given by path (None: none given) as loaded, and where it comes from: a run config as it
    is, a grid file as the run of its one cell for ``variant``."""
    if path is None:
        if variant is not None:
            raise ValueError(f"variant {show(variant)} picks a variant of a grid file given as the config "
                             "(config=, --config FILE); no config was given")
        return None
    path = Path(path)
    data = parse_yaml(read_config_bytes(path, MAX_CONFIG_BYTES), str(path))
    if not isinstance(data, dict):
        raise ValueError(f"{path}: a config must be a mapping (a run's {FALLBACK_CONFIG} or a grid file), "
                         f"got {type(data).__name__}")
    if any(k in data for k in _RUN_ONLY_KEYS):  # a run config
        cell = data.get("cell")
        own = cell.get("variant") if isinstance(cell, dict) else None
        if variant is not None and variant != own:
            raise ValueError(f"{path}: a run config (it holds {', '.join(k for k in _RUN_ONLY_KEYS if k in data)}), "
                             f"of variant {show(own)}: variant {show(variant)} picks a variant of a grid file only")
        return data, str(path)
    return _grid_run(path, data, variant)


def _grid_run(path: Path, data: dict[Any, Any], variant: str | None) -> tuple[RunConfig, str]:
    """The resolved run of the one cell ``variant`` names in the grid file ``path`` (``data``: its mapping)."""
    variants = data.get("variants")
    size = count_runs(data.get("grid"), len(variants) if isinstance(variants, dict) else 1)
    if size > MAX_GRID_RUNS:
        raise ValueError(f"{path}: the grid names {runs_text(size)} runs, more than the {MAX_GRID_RUNS} a grid "
                         f"file given as the config may name; pass the run's {FALLBACK_CONFIG} instead")
    runs = load_grid(path).runs()
    variants = list(dict.fromkeys(r.cell["variant"] for r in runs))
    chosen = variant if variant is not None else variants[0]
    if chosen not in variants:
        raise ValueError(f"{path}: no variant {show(chosen)} in the grid; its variants: {', '.join(variants)}")
    cells: dict[str, RunConfig] = {}
    for run in runs:
        if run.cell["variant"] == chosen:
            cells.setdefault(repr(run.cell), run)  # runs of one cell differ in their seed only
    if len(cells) > 1:
        names = "; ".join(" ".join(f"{k}={show(v)}" for k, v in run.cell.items() if k != "variant")
                          for run in list(cells.values())[:4])
        more = f"; and {len(cells) - 4} more" if len(cells) > 4 else ""
        raise ValueError(flat(
            f"{path}: variant {chosen!r} names {len(cells)} cells of the grid ({names}{more}); evaluation takes "
            f"the config of one: pass the {FALLBACK_CONFIG} of the run that saved the zip, or a grid file in "
            "which the variant names one cell", limit=600))
    return next(iter(cells.values())), f"{path} (variant {chosen})"  # resolved by load_grid: not resolved again


@dataclass(frozen=True)
class SavedModel:
    """What a model zip holds, read and checked: its config, the task and network it describes, the weights."""

    config: dict[str, Any]
    source: str  # where the config was read from, for messages
    task: MinefieldConfig
    network: dict[str, Any]  # the policy constructor's network kwargs
    state: dict[str, th.Tensor]


# ---------------------------------------------------------------------------- the run config
def _check_config(config: Any, source: str) -> tuple[dict[str, Any], MinefieldConfig, dict[str, Any]]:
    """A run config as read from YAML, checked by the run resolver (:func:`~.config.resolve_run`) (or a grid
    file's run, resolved already); with the task it describes and the network kwargs."""
    if isinstance(config, RunConfig):
        entry = _evaluated_learner(config.learner, source)
        return config.to_dict(), config.env, entry.network_kwargs(config.algo)
    if not isinstance(config, dict):
        raise ValueError(f"{source}: the run config must be a mapping, got {type(config).__name__}")
    unknown = [k for k in config if k not in _RUN_KEYS]
    if unknown:
        raise ConfigError(f"unknown key(s) {show(unknown)}; a run config holds {', '.join(_RUN_KEYS)}", source)
    learner = config.get("learner")
    entry = _evaluated_learner(learner, source)
    env = _env_knobs(config.get("env"), source)
    algo = _algo_keys(entry, config.get("algo"), source)
    train = _section(config.get("train"), source, "train")
    seed = config.get("seed", 0)
    try:
        run = resolve_run(RunSpec(entry.name, env, algo, train), seed=seed if isinstance(seed, int) else 0)
    except SettingError as err:
        if err.section == "env":
            raise ConfigError(f"not a valid minefield: {err}", source, "env") from None
        raise ConfigError(err.reason, source, dotted((err.section, err.key)) if err.section else err.key) from None
    return config, run.env, entry.network_kwargs(run.algo)


def _evaluated_learner(learner: Any, source: str) -> Learner:
    """The registry's entry of ``learner``, a learner with a network (the others have nothing to evaluate)."""
    evaluated = [name for name, entry in LEARNERS.items() if isinstance(entry, Learner)]
    if not isinstance(learner, str) or learner not in LEARNERS:
        raise ConfigError(f"must be one of {', '.join(evaluated)} (the learners this package evaluates), "
                          f"got {show(learner)}", source, "learner")
    entry = LEARNERS[learner]
    if not isinstance(entry, Learner):
        raise ConfigError(f"learner {learner!r} is a baseline with no network (it learns nothing and saves no "
                          "parameters): there is nothing to evaluate; its run folder's trials.csv is its result",
                          source, "learner")
    return entry


def _section(value: Any, source: str, name: str) -> dict[Any, Any]:
    if value is None:
        return {}
    if not isinstance(value, dict):
        raise ConfigError(f"must be a mapping, got {show(value)}", source, name)
    return value


def _env_knobs(env: Any, source: str) -> dict[str, Any]:
    """The ``env`` knobs as plain values (the resolver checks them)."""
    if not isinstance(env, dict):
        raise ConfigError(f"must be a mapping of minefield knobs, got {show(env)}", source, "env")
    for key, value in env.items():
        if not isinstance(key, str):
            raise ConfigError(f"knob names are strings, got {show(key)}", source, "env")
        if not isinstance(value, (str, int, float)) or len(str(value)) > 100:  # no lists, maps, or long texts
            raise ConfigError(f"not a minefield knob value: {show(value)}", source, dotted(("env", key)))
    return env


def _algo_keys(learner: Learner, algo: Any, source: str) -> dict[str, Any]:
    """The run's ``algo`` keys, with ``algo.policy_kwargs`` (which may repeat the network keys of the
    registry's learners, and wins) laid on top; its keys are checked here, for their path."""
    algo = _section(algo, source, "algo")
    policy_kwargs = _section(algo.get("policy_kwargs"), source, "algo.policy_kwargs")
    network_keys = list(dict.fromkeys(key for other in LEARNERS.values() if isinstance(other, Learner)
                                      for key in other.network))
    values = {key: value for key, value in algo.items() if key != "policy_kwargs"}
    for key, value in policy_kwargs.items():
        path = ("algo", "policy_kwargs", key)
        if key not in network_keys:
            raise ConfigError(f"unknown network key; known: {', '.join(network_keys)}", source, dotted(path))
        try:
            values[key] = check_algo(key, value, learner.name)
        except SettingError as err:
            raise ConfigError(err.reason, source, dotted(path)) from None
    return values


# ---------------------------------------------------------------------------- reading a model
def read_config(zip_path: Path, config: str | os.PathLike[str] | None = None,
                variant: str | None = None) -> dict[str, Any]:
    """The run config a model is evaluated with, checked: ``config`` if given, else the zip's
    ``sb3_pcdqn.yaml``, else ``config.yaml`` beside it."""
    with open_archive(zip_path) as archive:
        data, source = _given_config(config, variant) or _own_config(archive, zip_path)
    return _check_config(data, source)[0]


def read_model(zip_path: Path, config: str | os.PathLike[str] | None = None,
               variant: str | None = None) -> SavedModel:
    """Read and check the zip, in this order: the file, the zip, a policy member, the config (``config``
    if given, else the zip's own), the weights."""
    with open_archive(zip_path) as archive:
        _check_policy_member(archive, zip_path)
        data, source = _given_config(config, variant) or _own_config(archive, zip_path)
        run_config, task, network = _check_config(data, source)
        learner = LEARNERS[run_config["learner"]]
        assert isinstance(learner, Learner)  # _check_config refuses the others
        numbers = saved_numbers(learner, task, network)
        limit = min(MAX_POLICY_BYTES, 8 * numbers + POLICY_SLACK)
        why = (f"the {limit} bytes that the config's {run_config['learner']} network can fill ({numbers} weights and "
               f"biases, online and target, at 8 bytes each, plus {size_text(POLICY_SLACK)}): the config does not "
               "describe these weights, or the zip is damaged") if limit < MAX_POLICY_BYTES else None
        raw = _read_member(archive, POLICY_MEMBER, limit, zip_path, why)
    return SavedModel(run_config, source, task, network, _load_state(raw, zip_path))
