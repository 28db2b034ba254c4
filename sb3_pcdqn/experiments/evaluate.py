"""Evaluate a saved model: greedy trials on the env its config describes, a trials CSV, a GIF (SPEC 6).

A model zip written by the runner is an SB3 zip (``model.save``) with one extra member,
``sb3_pcdqn.yaml``, holding the run's resolved config:

=========  ===========================================================================================
key        content
=========  ===========================================================================================
learner    ``pcdqn``, ``sb3_dqn`` or ``qrdqn``
env        the minefield knobs, as given to :func:`sb3_pcdqn.make_minefield_vec_env`
algo       the learner's kwargs; the network is built from ``net_arch`` (all learners, default
           ``[256]``), ``dueling`` (default True) and ``dueling_net_arch`` (default ``[]``) for pcdqn,
           ``n_quantiles`` (default 50) for qrdqn (each also read from ``algo.policy_kwargs``)
train      ``trials``, ``interval``, ``n_worlds`` (the evaluation's default number of worlds)
name, ...  ``name``, ``run_id``, ``cell``, ``seed``: not used here
=========  ===========================================================================================

A zip without that member takes its config from ``config.yaml`` beside it (the run folder's).

**Loading is safe by default.** An SB3 zip's ``data`` member stores objects (schedules, spaces, the
policy class, ...) as cloudpickle, and unpickling runs whatever code the file's author put there.
:func:`load_policy` (and :func:`evaluate`) without ``trust`` never reads ``data``: the network is built
from the YAML config (``yaml.safe_load``) and its weights are read from ``policy.pth`` by
``torch.load(..., weights_only=True)``, which only accepts tensors and plain containers. Pass
``trust=True`` only for zips you made yourself: it loads through the learner's own ``load``.
"""

from __future__ import annotations

import io
import os
import pickle
import zipfile
import zlib
from collections.abc import Callable, Mapping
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
from sb3_pcdqn.evaluation import outcome_rates, run_trials
from sb3_pcdqn.experiments.config import LEARNERS
from sb3_pcdqn.experiments.runner import CONFIG_MEMBER, trials_csv, write_atomic

"""Name of the zip member holding the run's config."""
FALLBACK_CONFIG = "config.yaml"
"""The run folder's config, read when the zip has no :data:`CONFIG_MEMBER`."""
POLICY_MEMBER = "policy.pth"
"""Columns of the trials CSV (the runner's ``trials.csv`` layout)."""

_DEFAULT_NET_ARCH = [256]
_DEFAULT_N_QUANTILES = 50
_GIF_TRIALS = 3  # trials of world 0 drawn in the GIF (fewer when fewer are evaluated)
_GIF_MAX_FRAMES = 600
_GIF_FRAME_MS = 250  # 4 fps
_GIF_TRIAL_END_MS = 1000  # the last frame of a trial stays longer
_GIF_CELL = 24  # pixels per cell
_CRASHES = (OUTCOMES.index("hit_mine") + 1, OUTCOMES.index("collision") + 1)  # outcome codes marked x


# ---------------------------------------------------------------------------- reading the zip
def _open_zip(zip_path: Path) -> zipfile.ZipFile:
    try:
        return zipfile.ZipFile(zip_path)
    except zipfile.BadZipFile as e:
        raise ValueError(f"{zip_path}: not a zip file, or a corrupted one ({e})") from e


def _read_member(archive: zipfile.ZipFile, name: str, zip_path: Path) -> bytes:
    try:
        return archive.read(name)
    except (zipfile.BadZipFile, zlib.error, EOFError, OSError) as e:
        raise ValueError(f"{zip_path}: member {name!r} is corrupted ({e})") from e


def read_run_config(zip_path: str | os.PathLike[str]) -> dict[str, Any]:
    """The run config saved with a model: the zip's ``sb3_pcdqn.yaml``, else ``config.yaml`` beside it.

    Read with ``yaml.safe_load``; checked for a known ``learner`` and an ``env`` mapping.

    :raises ValueError: the file is not a (readable) zip, neither config exists, or the config is malformed.
    """
    zip_path = Path(zip_path)
    with _open_zip(zip_path) as archive:
        text = _read_member(archive, CONFIG_MEMBER, zip_path) if CONFIG_MEMBER in archive.namelist() else None
    source = f"{zip_path}:{CONFIG_MEMBER}"
    if text is None:
        fallback = zip_path.parent / FALLBACK_CONFIG
        if not fallback.is_file():
            raise ValueError(
                f"{zip_path}: no run config found: the zip has no {CONFIG_MEMBER!r} member and there is no "
                f"{FALLBACK_CONFIG} beside it ({fallback}); a zip saved by plain model.save() does not "
                "record the environment it was trained on"
            )
        text, source = fallback.read_bytes(), str(fallback)
    try:
        config = yaml.safe_load(text)
    except yaml.YAMLError as e:
        raise ValueError(f"{source}: not valid YAML ({e})") from e
    _check_config(config, source)
    return config


def _check_config(config: Any, source: str) -> None:
    if not isinstance(config, dict):
        raise ValueError(f"{source}: the run config must be a mapping, got {type(config).__name__}")
    if config.get("learner") not in LEARNERS:
        raise ValueError(f"{source}: 'learner' must be one of {list(LEARNERS)}, got {config.get('learner')!r}")
    if not isinstance(config.get("env"), dict):
        raise ValueError(f"{source}: 'env' must be a mapping of minefield knobs, got {config.get('env')!r}")
    for key in ("algo", "train"):
        if not isinstance(config.get(key) or {}, dict):
            raise ValueError(f"{source}: {key!r} must be a mapping, got {config.get(key)!r}")


def _read_policy_state(zip_path: Path) -> dict[str, th.Tensor]:
    """``policy.pth`` of the zip as a state dict, by ``torch.load(weights_only=True)`` (never unpickles code)."""
    with _open_zip(zip_path) as archive:
        names = archive.namelist()
        if POLICY_MEMBER not in names:
            raise ValueError(
                f"{zip_path}: not an SB3 model zip (no {POLICY_MEMBER!r} member; members: {sorted(names)})"
            )
        raw = _read_member(archive, POLICY_MEMBER, zip_path)
    try:
        state = th.load(io.BytesIO(raw), map_location="cpu", weights_only=True)
    except (pickle.UnpicklingError, RuntimeError, EOFError, zipfile.BadZipFile) as e:
        raise ValueError(
            f"{zip_path}: {POLICY_MEMBER!r} is not a plain tensor state dict (refused by "
            f"torch.load(weights_only=True)): {e}"
        ) from e
    if not isinstance(state, Mapping) or not all(isinstance(v, th.Tensor) for v in state.values()):
        raise ValueError(f"{zip_path}: {POLICY_MEMBER!r} does not hold a state dict of tensors")
    return dict(state)


# ---------------------------------------------------------------------------- the network
def _net_kwarg(algo: Mapping[str, Any], name: str, default: Any) -> Any:
    policy_kwargs = algo.get("policy_kwargs") or {}
    return policy_kwargs.get(name, algo.get(name, default))


def _network_kwargs(config: Mapping[str, Any]) -> dict[str, Any]:
    """The policy constructor's network kwargs for the config's learner, defaults filled in."""
    algo = config.get("algo") or {}
    kwargs: dict[str, Any] = {"net_arch": list(_net_kwarg(algo, "net_arch", _DEFAULT_NET_ARCH))}
    if config["learner"] == "pcdqn":
        kwargs["dueling"] = bool(_net_kwarg(algo, "dueling", True))
        kwargs["dueling_net_arch"] = list(_net_kwarg(algo, "dueling_net_arch", None) or [])
    elif config["learner"] == "qrdqn":
        kwargs["n_quantiles"] = int(_net_kwarg(algo, "n_quantiles", _DEFAULT_N_QUANTILES))
    return kwargs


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
def _check_env(config: Mapping[str, Any], env: Any, zip_path: Path) -> None:
    """The env's spaces must be the ones the saved config's env knobs give."""
    try:
        task = MinefieldConfig.from_kwargs(**config["env"])
    except (TypeError, ValueError) as e:
        raise ValueError(f"{zip_path}: the saved config's env is not a valid minefield: {e}") from e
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


def _check_input_size(state: Mapping[str, th.Tensor], env: Any, zip_path: Path) -> None:
    """The first layer of the saved weights must take the env's observation size."""
    first = next(((k, v) for k, v in state.items() if v.ndim == 2), None)
    obs_dim = int(env.observation_space.shape[0])
    if first is not None and first[1].shape[1] != obs_dim:
        raise ValueError(
            f"{zip_path}: observation size mismatch: the saved weights take observations of size "
            f"{first[1].shape[1]} (layer {first[0]!r}), the environment built from the config gives "
            f"{obs_dim}; was the config changed (n_agents, id_encoding), or does the config belong to another run?"
        )


def _load_weights(policy: BasePolicy, state: dict[str, th.Tensor], learner: str, kwargs: dict[str, Any],
                  zip_path: Path) -> None:
    expected = policy.state_dict()
    problems = [f"missing {k}" for k in expected if k not in state]
    problems += [f"unexpected {k}" for k in state if k not in expected]
    problems += [f"{k}: saved {tuple(state[k].shape)}, built {tuple(v.shape)}"
                 for k, v in expected.items() if k in state and state[k].shape != v.shape]
    fit = f"{zip_path}: the saved weights do not fit the {learner} network built from the config ({kwargs})"
    if problems:
        more = f" (and {len(problems) - 5} more)" if len(problems) > 5 else ""
        raise ValueError(f"{fit}: {'; '.join(problems[:5])}{more}")
    try:
        policy.load_state_dict(state)
    except RuntimeError as e:
        raise ValueError(f"{fit}: {e}") from e


# ---------------------------------------------------------------------------- public API
def load_policy(zip_path: str | os.PathLike[str], env: Any, trust: bool = False) -> BasePolicy:
    """The greedy policy of a saved model, on the CPU in evaluation mode.

    :param zip_path: a model zip written by the runner (see the module docstring).
    :param env: the env it will act in (its spaces must be those of the saved config's env).
    :param trust: False (default): build the network from the YAML config and read only the tensors of
        ``policy.pth`` (``torch.load(weights_only=True)``); nothing in the zip is unpickled, so a
        crafted zip cannot run code. True: load through the learner's own ``load`` (``PCDQN``,
        ``stable_baselines3.DQN``, ``sb3_contrib.QRDQN``), which **unpickles the zip's ``data`` member
        and can run arbitrary code**: only for zips from a trusted source.
    :return: an SB3 policy; ``predict(obs, deterministic=True)`` gives one action per row of ``obs``.
    :raises ValueError: not a zip or corrupted, not an SB3 model zip, no run config, weights that do
        not fit the configured network, or an env whose spaces differ from the config's or the weights'.
    """
    zip_path = Path(zip_path)
    config = read_run_config(zip_path)
    learner = config["learner"]
    _check_env(config, env, zip_path)
    state = _read_policy_state(zip_path)
    _check_input_size(state, env, zip_path)
    if trust:
        policy = _learner_class(learner).load(zip_path, env=env, device="cpu").policy
    else:
        kwargs = _network_kwargs(config)
        policy = _build_policy(learner, env.observation_space, env.action_space, kwargs)
        _load_weights(policy, state, learner, kwargs, zip_path)
    policy.set_training_mode(False)
    return policy


def evaluate(zip_path: str | os.PathLike[str], trials: int, seed: int | None,
             csv_path: str | os.PathLike[str] | None = None, gif_path: str | os.PathLike[str] | None = None,
             trust: bool = False, n_worlds: int | None = None) -> dict[str, Any]:
    """Greedy trials of a saved model on the env its config describes.

    :param zip_path: the model zip (see the module docstring for its config).
    :param trials: trials to run (world-episodes, over all worlds).
    :param seed: keys the worlds; one seed replays the same trials.
    :param csv_path: if given, one row per trial (``TRIAL_COLUMNS``, the runner's ``trials.csv``
        layout, ``team_return`` to 6 decimals), written atomically.
    :param gif_path: if given, an animated GIF of world 0 over its first (up to 3) trials: the field,
        the pheromone level, agents and their paths, 4 frames a second.
    :param trust: see :func:`load_policy`; True unpickles the zip and can run arbitrary code.
    :param n_worlds: worlds stepped together (default: the config's ``train.n_worlds``, else 1).
    :return: ``{"rates": {outcome: share of agents}, "records": [trial record, ...]}``.
    """
    config = read_run_config(zip_path)
    n_worlds = n_worlds or (config.get("train") or {}).get("n_worlds") or 1
    env = make_minefield_vec_env(n_worlds=int(n_worlds), seed=seed, **config["env"])
    policy = load_policy(zip_path, env, trust=trust)
    records = run_trials(policy, env, trials, seed=seed)
    if csv_path is not None:
        Path(csv_path).parent.mkdir(parents=True, exist_ok=True)
        write_atomic(Path(csv_path), trials_csv(records))
    if gif_path is not None:
        _write_gif(policy, config, seed, min(trials, _GIF_TRIALS), Path(gif_path))
    return {"rates": outcome_rates(records), "records": records}


# ---------------------------------------------------------------------------- outputs
def _write_gif(policy: BasePolicy, config: Mapping[str, Any], seed: int | None, n_trials: int, path: Path) -> None:
    """Animate world 0 of a one-world env with ``seed`` (the trials ``run_trials`` replays with it).

    The simulation is stepped directly so that each trial's last step is drawn before the world
    restarts; actions come from the VecEnv's observations (those of agents off the field zeroed).
    """
    from PIL import Image, ImageDraw

    env = make_minefield_vec_env(n_worlds=1, seed=seed, **config["env"])
    sim, S, c = env.sim, env.config.size, _GIF_CELL
    obs = sim.reset(seed)[0]
    paths: list[list[tuple[int, int]]] = [[] for _ in range(env.n_agents)]

    def draw(trial: int, step: int, moved: np.ndarray) -> Image.Image:
        """The frame after a step; ``moved``: agents that were on the field before it (their cells extend)."""
        core = sim.core
        for k in np.flatnonzero(moved).tolist():
            paths[k].append((int(core.x[0, k]), int(core.y[0, k])))
        img = Image.fromarray(render_world(sim, 0, cell=c))
        pen = ImageDraw.Draw(img)

        def centre(xy: tuple[int, int]) -> tuple[float, float]:
            return xy[0] * c + (c - 1) / 2, (S - 1 - xy[1]) * c + (c - 1) / 2

        for k, cells in enumerate(paths):
            colour = tuple(int(v) for v in _AGENTS[k % len(_AGENTS)])
            if len(cells) > 1:
                pen.line([centre(xy) for xy in cells], fill=colour, width=max(2, c // 8))
            if cells and int(core.outcome[0, k]) in _CRASHES:  # hit a mine or collided: x at its last cell
                (x0, y0), r = centre(cells[-1]), c * 0.35
                pen.line([(x0 - r, y0 - r), (x0 + r, y0 + r)], fill=colour, width=3)
                pen.line([(x0 - r, y0 + r), (x0 + r, y0 - r)], fill=colour, width=3)
        framed = Image.new("RGB", (img.width, img.height + 14), (255, 255, 255))
        framed.paste(img, (0, 14))
        ImageDraw.Draw(framed).text((3, 1), f"trial {trial + 1}  step {step}", fill=(0, 0, 0))
        return framed

    frames, durations = [draw(0, 0, sim.core.active[0])], [_GIF_FRAME_MS]
    trial = step = 0
    while trial < n_trials and len(frames) < _GIF_MAX_FRAMES:
        actions, _ = policy.predict(obs, deterministic=True)
        step_obs, _, res = sim.step(np.asarray(actions).reshape(1, -1))
        step += 1
        frames.append(draw(trial, step, res.was_active[0]))
        durations.append(_GIF_FRAME_MS)
        obs = step_obs[0] * sim.core.active[0][:, None]  # off-field agents observe zeros, as in the VecEnv
        if res.world_done[0]:
            durations[-1] = _GIF_TRIAL_END_MS
            trial, step = trial + 1, 0
            if trial < n_trials:
                obs = sim.next_trial(np.array([0]))[0]
                paths = [[] for _ in range(env.n_agents)]
                frames.append(draw(trial, 0, sim.core.active[0]))
                durations.append(_GIF_FRAME_MS)

    gif = io.BytesIO()
    frames[0].save(gif, format="GIF", save_all=True, append_images=frames[1:], duration=durations, loop=0)
    path.parent.mkdir(parents=True, exist_ok=True)
    write_atomic(path, gif.getvalue())
