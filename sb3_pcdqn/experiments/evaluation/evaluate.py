"""Evaluate a saved model: greedy trials on the env its config describes, a trials CSV, a GIF.

The command line's ``sb3-pcdqn evaluate`` (README.md, section "Command line") calls :func:`evaluate`;
the env, its knobs and its trial records are described in docs/environment.md. The zip is read, and its
config checked, by :mod:`.saved_model` (where the config comes from, and why nothing is unpickled); this
module checks the weights against the env and the network, bounds the evaluation and runs it.

A model zip written by the runner is an SB3 zip (``model.save``) with one extra member,
``sb3_pcdqn.yaml``, holding the run's resolved config (``RunConfig.to_dict``):

=========  ===========================================================================================
key        content
=========  ===========================================================================================
learner    a learner of :data:`~sb3_pcdqn.experiments.schema.learners.LEARNERS` (``pcdqn``, ``sb3_dqn``, ``qrdqn``)
env        the minefield knobs, as given to :func:`sb3_pcdqn.make_minefield_vec_env`
algo       the learner's kwargs (checked as a grid file's ``algo``); the network is built from the
           learner's network keys (:meth:`~sb3_pcdqn.experiments.schema.learners.Learner.network_kwargs`:
           ``net_arch`` for all, default ``[256]``; ``dueling`` (default True) and ``dueling_net_arch``
           (default ``[]``), ``distributional`` (default False) and ``n_quantiles`` (default 50) for pcdqn;
           ``n_quantiles`` (default 50) for qrdqn), each also read from
           ``algo.policy_kwargs``
train      ``trials``, ``interval``, ``n_worlds`` (the evaluation's default number of worlds)
name, ...  ``name``, ``run_id``, ``cell``, ``seed``: not used here
=========  ===========================================================================================

A zip saved by ``PCDQN.save`` (or SB3's ``save``) records no config: pass it by path (``config=``,
``--config FILE``: a run's ``config.yaml`` or a grid file and its ``variant``, see :mod:`.saved_model`).

**Loading is safe by default.** Without ``trust`` nothing is unpickled: the config is read by
``yaml.safe_load`` and ``policy.pth`` by ``torch.load(..., weights_only=True)``. The network is built
from the config and must take exactly the saved tensors. Pass ``trust=True`` only for zips you made
yourself: after the same checks it loads through the learner's own ``load``
(:meth:`~sb3_pcdqn.experiments.schema.learners.Learner.algorithm_class`), which unpickles ``data``.

**Every evaluation is bounded.** Whatever the config says, one evaluation builds and steps at most
what a real run could have: the env's own bounds (:meth:`sb3_pcdqn.envs.config.MinefieldConfig.validate`:
``size`` <= 256, ``n_agents`` <= 1024, ``sense_range`` <= 256, ``max_steps`` <= 10000, ...), at most
``MAX_CELLS`` cells and ``MAX_SLOTS`` agents over all worlds, and one step (all worlds at once) that
senses at most ``MAX_STEP_SENSE`` cells (sonar rays and attractor discs), takes at most
``MAX_STEP_MACS`` multiply-adds through the network and holds at most ``MAX_STEP_UNITS`` numbers in
one layer (the network's layers are at most 64 of at most 4096 units, ``n_quantiles`` at most 1000:
the grid schema's bounds). A world finishes a trial at least every ``max_steps`` steps, so ``trials``
trials of ``n_worlds`` worlds take at most ``ceil(trials / n_worlds) * max_steps`` such steps, and the
GIF at most 600 more (one a frame; its frames hold at most 2**26 pixels together): an evaluation whose
agent-steps (those steps times ``n_worlds * n_agents``) could exceed ``MAX_AGENT_STEPS`` (50 million;
``max_agent_steps=``, ``--max-agent-steps`` raises it) is refused before it starts. ``train.trials``
and ``train.interval`` are checked but not used. The zip's ``policy.pth`` is read only up to the size
the config's network can fill (:data:`~.saved_model.MAX_POLICY_BYTES`), and weights that are not all
finite are refused.

Anything wrong with the file (not a zip, damaged, from another package, a config or weights that do
not describe a model of this package, a config beyond those bounds) is a ``ValueError`` (a missing
file: ``FileNotFoundError``) whose message is one line naming the file and the problem.
"""

from __future__ import annotations

import math
import os
import re
import secrets
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.policies import BasePolicy

from sb3_pcdqn.envs.config import MinefieldConfig
from sb3_pcdqn.envs.records import outcome_rates
from sb3_pcdqn.envs.render import GIF_MAX_FRAMES, trials_gif
from sb3_pcdqn.envs.vec_env import make_minefield_vec_env
from sb3_pcdqn.errors import ConfigError
from sb3_pcdqn.experiments.evaluation.saved_model import POLICY_MEMBER, SavedModel, read_config, read_model
from sb3_pcdqn.experiments.folders.files import write_atomic
from sb3_pcdqn.experiments.folders.run_folder import trials_csv
from sb3_pcdqn.experiments.schema.learners import LEARNERS, Learner
from sb3_pcdqn.experiments.schema.limits import MAX_AGENT_STEPS
from sb3_pcdqn.experiments.schema.network_size import network_cost
from sb3_pcdqn.experiments.schema.yaml_reader import flat, show
from sb3_pcdqn.rollouts import run_trials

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

# the names of the tensors of a network that no learner here saves, for a hint when the saved weights are
# of another kind than the config's learner (the learners' own come from the registry): (pattern every key
# matches, what it is)
_OTHER_FAMILIES = ((r"(mlp_extractor|action_net|value_net)\.", "an actor-critic policy (PPO, A2C), not a Q-network"),
                   (r"(actor|critic)(_target)?\.", "an actor-critic policy (SAC, TD3, DDPG), not a Q-network"))


# ---------------------------------------------------------------------------- the network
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
            f"{first[1].shape[1]} (layer {show(first[0])}), the environment built from the config gives "
            f"{task.obs_dim}; was the config changed (n_agents, id_encoding), or does the config belong to another run?"
        )


def _family(state: Mapping[str, th.Tensor]) -> tuple[str | None, str] | None:
    """Which kind of network the saved weights are of, from their names: (learner, description), or None.

    The learners' own (:attr:`~sb3_pcdqn.experiments.schema.learners.Learner.weights`), in registry order, then
    networks of other kinds."""
    families: list[tuple[str, str | None, str]] = [
        (learner.weights, name, learner.description) for name, learner in LEARNERS.items()
        if isinstance(learner, Learner)]
    families += [(pattern, None, family) for pattern, family in _OTHER_FAMILIES]
    for pattern, learner, family in families:
        if all(re.match(pattern, k) for k in state):
            return learner, family
    return None


def _check_capacity(saved: SavedModel, zip_path: Path) -> None:
    """Refuse, before building it, a configured network larger than the saved weights could fill.

    The count is a lower bound of the network's weights (the weight matrices of the learner's layer chains,
    :attr:`~.learners.Learner.chains`, of the online network alone); the saved numbers are counted by
    storage, so views cannot inflate them.
    """
    learner = LEARNERS[saved.config["learner"]]
    assert isinstance(learner, Learner)  # read_model refuses the others
    chains = learner.chains(saved.task, saved.network)
    needed, _ = network_cost(learner, saved.task, saved.network)
    layers = sum(len(chain) - 1 for chain in chains)
    storages = {}
    for v in saved.state.values():
        storage = v.untyped_storage()
        storages[(storage.data_ptr(), storage.nbytes())] = storage.nbytes() // max(1, v.element_size())
    held, matrices = sum(storages.values()), sum(v.ndim == 2 for v in saved.state.values())
    if needed > held or layers > matrices:
        raise _misfit(saved, zip_path, f"it has at least {needed} weights in {layers} layers, "
                                       f"{POLICY_MEMBER!r} holds {held} numbers in {matrices} matrices")


def _misfit(saved: SavedModel, zip_path: Path, problem: str) -> ValueError:
    """The error for weights that do not fit the configured network, with a hint at what they are."""
    learner, task = saved.config["learner"], saved.task
    family = _family(saved.state)
    hint = f"; they look like the weights of {family[1]}" if family and family[0] != learner else ""
    return ValueError(f"{zip_path}: the saved weights do not fit the {learner} network built from {saved.source} "
                      f"({saved.network}, observations of size {task.obs_dim}, {task.n_actions} actions): "
                      f"{problem}{hint}")


def _load_weights(policy: BasePolicy, saved: SavedModel, zip_path: Path) -> None:
    state = saved.state
    expected = policy.state_dict()
    problems = [f"missing {k}" for k in expected if k not in state]
    problems += [f"unexpected {show(k)}" for k in state if k not in expected]
    problems += [f"{k}: saved {tuple(state[k].shape)}, built {tuple(v.shape)}"
                 for k, v in expected.items() if k in state and state[k].shape != v.shape]
    problems += [f"{k}: saved {state[k].dtype}, built {v.dtype}" for k, v in expected.items()
                 if k in state and (state[k].is_floating_point() != v.is_floating_point() or state[k].is_complex())]
    if problems:
        more = f" (and {len(problems) - 4} more)" if len(problems) > 4 else ""
        raise _misfit(saved, zip_path, flat("; ".join(problems[:4]), limit=400) + more)
    try:
        policy.load_state_dict(state)
    except RuntimeError as e:
        raise _misfit(saved, zip_path, flat(e)) from None


def _disc_cells(radius: int) -> int:
    """Cells (dx, dy) with dx^2 + dy^2 <= radius^2: an agent's attractor candidates."""
    return sum(2 * math.isqrt(radius * radius - dy * dy) + 1 for dy in range(-radius, radius + 1))


def _check_n_worlds(n_worlds: Any, saved: SavedModel) -> int:
    """``n_worlds`` as an int, once the evaluation it makes is within the bounds of the module docstring."""
    if isinstance(n_worlds, bool) or not isinstance(n_worlds, (int, np.integer)) or n_worlds < 1:
        raise ValueError(f"n_worlds must be a positive integer, got {show(n_worlds)}")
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
    learner = LEARNERS[saved.config["learner"]]
    assert isinstance(learner, Learner)  # read_model refuses the others
    macs, widest = network_cost(learner, task, saved.network)
    if slots * macs > MAX_STEP_MACS or slots * widest > MAX_STEP_UNITS:
        sizes = {k: v for k, v in saved.network.items() if k in ("net_arch", "dueling_net_arch", "n_quantiles")}
        if not saved.network.get("distributional", True):  # pcdqn's quantiles count only when distributional
            sizes.pop("n_quantiles", None)
        raise ConfigError(
            f"one step of {slots} agents ({n_worlds} worlds of {task.n_agents}) through the {saved.config['learner']} "
            f"network {show(sizes)} takes {slots * macs} multiply-adds and a layer of {slots * widest} "
            f"numbers, more than an evaluation computes ({MAX_STEP_MACS} multiply-adds, {MAX_STEP_UNITS} numbers); "
            "pass fewer worlds (n_worlds), or is the config damaged?", saved.source, "algo")
    return n_worlds


def agent_steps(trials: int, n_worlds: int, task: MinefieldConfig, gif: bool = False) -> int:
    """The most agent-steps ``trials`` greedy trials in ``n_worlds`` worlds of ``task`` may take: every world
    ends a trial at least every ``max_steps`` steps, so ``ceil(trials / n_worlds) * max_steps`` steps of all
    agents suffice; with ``gif``, the replay's steps more (at most one a frame:
    :data:`~sb3_pcdqn.envs.render.GIF_MAX_FRAMES`)."""
    steps = -(-trials // n_worlds) * task.max_steps + (GIF_MAX_FRAMES if gif else 0)
    return steps * n_worlds * task.n_agents


def _check_budget(trials: Any, n_worlds: int, saved: SavedModel, gif: bool, budget: Any) -> int:
    """``trials`` as an int, once the evaluation it makes fits ``budget`` agent-steps (:func:`agent_steps`)."""
    for name, value in (("trials", trials), ("max_agent_steps", budget)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
            raise ValueError(f"{name} must be a positive integer, got {show(value)}")
    task, trials = saved.task, int(trials)
    needed = agent_steps(trials, n_worlds, task, gif)
    if needed > budget:
        raise ValueError(
            f"{trials} trials in {n_worlds} worlds of {task.n_agents} agents (max_steps {task.max_steps}"
            f"{', and the GIF' if gif else ''}) may take {needed} agent-steps, more than the evaluation budget of "
            f"{int(budget)}; pass fewer trials, or raise the budget with --max-agent-steps N (max_agent_steps= in "
            "Python)")
    return trials


def _policy(saved: SavedModel, env: Any, trust: bool, zip_path: Path) -> BasePolicy:
    """The checked weights in the network the config describes; or, with ``trust``, the learner's own load."""
    learner = LEARNERS[saved.config["learner"]]
    assert isinstance(learner, Learner)  # read_model refuses the others
    _check_env(saved.task, env, zip_path)
    _check_input_size(saved.state, saved.task, zip_path)
    _check_capacity(saved, zip_path)
    policy = learner.build_policy(env.observation_space, env.action_space, saved.network)
    _load_weights(policy, saved, zip_path)
    if trust:
        cls = learner.algorithm_class()
        try:
            policy = cls.load(zip_path, env=env, device="cpu").policy
        except Exception as e:  # the file passed every check above: report what SB3's loader says
            raise ValueError(f"{zip_path}: {cls.__name__}.load (--trust) failed: {type(e).__name__}: "
                             f"{flat(e)}") from None
    policy.set_training_mode(False)
    return policy


# ---------------------------------------------------------------------------- public API
def read_run_config(zip_path: str | os.PathLike[str], config: str | os.PathLike[str] | None = None,
                    variant: str | None = None) -> dict[str, Any]:
    """The run config a model is evaluated with: ``config`` if given, else the zip's ``sb3_pcdqn.yaml``,
    else ``config.yaml`` beside it (see :mod:`.saved_model`).

    Read with ``yaml.safe_load`` and checked: the keys of a run config only, a known ``learner``, valid
    ``env`` knobs that can be laid out, ``algo`` and ``train`` keys as a grid file takes them.

    :param config: a run's ``config.yaml`` or a grid file, for a zip saved by ``PCDQN.save()``; it wins
        over the zip's own config.
    :param variant: the grid file's variant (default: its first); it must name exactly one cell.
    :raises ValueError: the file is not a (readable) zip, no config exists, or the config is malformed.
    :raises FileNotFoundError: there is no such file (the zip, or ``config``).
    """
    return read_config(Path(zip_path), config, variant)


def load_policy(zip_path: str | os.PathLike[str], env: Any, trust: bool = False,
                config: str | os.PathLike[str] | None = None, variant: str | None = None) -> BasePolicy:
    """The greedy policy of a saved model, on the CPU in evaluation mode.

    :param zip_path: a model zip written by the runner, or by ``PCDQN.save()`` with ``config`` (see the
        module docstring).
    :param env: the env it will act in (its spaces must be those of the config's env).
    :param trust: False (default): build the network from the YAML config and read only the tensors of
        ``policy.pth`` (``torch.load(weights_only=True)``); nothing in the zip is unpickled, so a
        crafted zip cannot run code. True: after the same checks, load through the learner's own
        ``load`` (its :meth:`~sb3_pcdqn.experiments.schema.learners.Learner.algorithm_class`: ``PCDQN``,
        ``sb3_pcdqn.baselines.TrialDQN``, ``sb3_pcdqn.baselines.TrialQRDQN``, subclasses of SB3's ``DQN``
        and sb3-contrib's ``QRDQN``), which **unpickles the zip's ``data`` member and can run arbitrary
        code**: only for zips from a trusted source.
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
    return _policy(read_model(zip_path, config, variant), env, trust, zip_path)


def evaluate(zip_path: str | os.PathLike[str], trials: int, seed: int | None,
             csv_path: str | os.PathLike[str] | None = None, gif_path: str | os.PathLike[str] | None = None,
             trust: bool = False, n_worlds: int | None = None, config: str | os.PathLike[str] | None = None,
             variant: str | None = None, max_agent_steps: int = MAX_AGENT_STEPS) -> dict[str, Any]:
    """Greedy trials of a saved model on the env its config describes.

    :param zip_path: the model zip (see the module docstring for its config and how it is read).
    :param trials: trials to run (world-episodes, over all worlds).
    :param seed: keys the worlds; one seed replays the same trials (None: a fresh one, drawn here).
    :param csv_path: if given, one row per trial (the runner's ``trials.csv`` layout, ``team_return``
        to 6 decimals), written atomically; ``trial`` numbers the trials over all worlds in the order
        they finished, from 0.
    :param gif_path: if given, an animated GIF of the first (up to 3) evaluated trials of world 0 (of the
        first trial's world when none of world 0 is among them), drawn by
        :func:`sb3_pcdqn.envs.render.trials_gif`: the field, the pheromone level, agents and their
        paths, 4 frames a second, each frame captioned with the trial's ``trial`` number of the CSV, its
        world and the step. The trials are replayed in an env of as many worlds as the evaluation's, so
        they are the evaluation's own. At most 600 frames are drawn (fewer for large fields); a trial
        cut short there is not listed in ``"gif"``.
    :param trust: see :func:`load_policy`; True unpickles the zip and can run arbitrary code.
    :param n_worlds: worlds stepped together (default: the config's ``train.n_worlds``, else 1).
    :param config: a run's ``config.yaml`` or a grid file; it wins over the zip's own config (see
        :func:`load_policy`).
    :param variant: with a grid file as ``config``: its variant (see :func:`load_policy`).
    :param max_agent_steps: the most agent-steps the evaluation may take (:func:`agent_steps`, counted
        before anything runs); default :data:`MAX_AGENT_STEPS`.
    :return: ``{"rates": {outcome: share of agents}, "records": [TrialRecord, ...]}``, and with
        ``gif_path`` ``"gif"``: the trials drawn to their end, ``[{"trial", "world", "outcomes"}, ...]``
        (``trial`` and ``outcomes`` as ``index`` and ``outcomes`` of their records).
    :raises ValueError: as :func:`load_policy`, and for a config beyond the bounds of the module docstring
        or an evaluation beyond ``max_agent_steps``.
    :raises FileNotFoundError: there is no such file.
    """
    zip_path = Path(zip_path)
    saved = read_model(zip_path, config, variant)
    n_worlds = _check_n_worlds(n_worlds or (saved.config.get("train") or {}).get("n_worlds") or 1, saved)
    trials = _check_budget(trials, n_worlds, saved, gif_path is not None, max_agent_steps)
    if seed is None:  # drawn here, so that the GIF's replay meets the same worlds
        seed = secrets.randbits(63)

    def env_of(knobs: dict[str, Any]) -> Any:
        try:
            return make_minefield_vec_env(n_worlds=n_worlds, seed=seed, **knobs)
        except ValueError as e:  # the VecEnv's own bounds
            raise ConfigError(flat(e), saved.source, "env") from None

    env = env_of(saved.config["env"])
    policy = _policy(saved, env, trust, zip_path)
    records = run_trials(policy, env, trials, seed=seed)
    result: dict[str, Any] = {"rates": outcome_rates(records), "records": records}
    if csv_path is not None:
        Path(csv_path).parent.mkdir(parents=True, exist_ok=True)
        write_atomic(Path(csv_path), trials_csv(records))
    if gif_path is not None:
        gif, result["gif"] = trials_gif(lambda obs: policy.predict(obs, deterministic=True)[0],
                                        env_of(saved.config["env"]), records, seed)
        Path(gif_path).parent.mkdir(parents=True, exist_ok=True)
        write_atomic(Path(gif_path), gif)
    return result
