"""The learner registry: what a grid's ``learner:`` can name, in one place.

A grid's ``learner:`` names an entry of :data:`LEARNERS`, of one of two kinds:

- a :class:`Learner` trains a network. Its entry answers everything the package asks of it: the
  ``algo`` keys it accepts, each with its check and its default (:data:`ALGO_SCHEMA` is the view by
  key; :func:`check_algo` checks one value); :meth:`Learner.build`, the algorithm on a VecEnv;
  whether and how its seeds train together (:attr:`Learner.pack`, :meth:`Learner.pack_key`);
  its network (:meth:`Learner.network_kwargs`, :attr:`Learner.chains`: the layer widths, from which
  :mod:`.network_size` counts a saved file's numbers and a forward pass's cost; :meth:`Learner.build_policy`,
  the network alone for ``evaluate``); :meth:`Learner.algorithm_class` (``--trust`` loads through its
  ``load``) and :attr:`Learner.weights` (a pattern every tensor name of its saved ``policy.pth``
  matches, to tell the user which learner a zip's weights belong to);
- a :class:`Scripted` baseline acts by a fixed rule: the ``planner`` (the whole field: what the task
  allows) and ``scripted`` (each agent's own observation: what a learner's inputs allow). It takes no
  ``algo`` keys, learns nothing, saves no parameters and never packs; ``evaluate`` refuses it.

Adding one is adding an entry to :data:`LEARNERS` (or, from a plugin, one call of :func:`register`).
Classes are named as ``"module:attribute"`` and imported on first use, so that validating a config
never imports a baseline's library (sb3-contrib).

The baselines (``sb3_dqn``, ``qrdqn``) take PCDQN's default for every hyperparameter they share with it
(:data:`PCDQN_DEFAULTS`), so that a comparison changes the algorithm only, and the same ``net_arch``.
"""

from __future__ import annotations

import importlib
import json
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, ClassVar, NamedTuple

from gymnasium import spaces
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.vec_env import VecEnv

from sb3_pcdqn.dqn.policies import DEFAULT_NET_ARCH
from sb3_pcdqn.envs.config import MinefieldConfig
from sb3_pcdqn.errors import SettingError, short_repr
from sb3_pcdqn.experiments.schema.checks import Check, boolean, integer, layers, learning_rate_of, rate, real

#: the keyword arguments of SB3's ``DQN`` that every learner here takes (checks of a grid file's values)
DQN_KEYS: dict[str, Check] = {
    "learning_rate": rate(),
    "buffer_size": integer(1, 10**8),
    "learning_starts": integer(0),
    "batch_size": integer(1, 1 << 16),
    "tau": real(0.0, 1.0, open_low=True),
    "gamma": real(0.0, 1.0),
    "train_freq": integer(1),
    "gradient_steps": integer(1, also=(-1,)),
    "target_update_interval": integer(1),
    "exploration_fraction": real(0.0, 1.0),
    "exploration_initial_eps": real(0.0, 1.0),
    "exploration_final_eps": real(0.0, 1.0),
    "max_grad_norm": real(0.0, math.inf, open_low=True),
    "net_arch": layers(),
}
N_STEPS: dict[str, Check] = {"n_steps": integer(1, 1000)}
N_QUANTILES: dict[str, Check] = {"n_quantiles": integer(1, 1000)}

PCDQN_DEFAULTS: dict[str, Any] = {
    "learning_rate": 0.00185, "buffer_size": 100_000, "learning_starts": 1000, "batch_size": 64, "tau": 1.0,
    "gamma": 0.99, "train_freq": 1, "gradient_steps": 1, "n_steps": 1, "target_update_interval": 2000,
    "exploration_fraction": 0.3, "exploration_initial_eps": 1.0, "exploration_final_eps": 0.02,
    "max_grad_norm": 10.0, "net_arch": list(DEFAULT_NET_ARCH), "dueling": True, "double_q": True,
    "prioritized": True, "alpha": 0.6, "beta_0": 0.4, "prio_eps": 1e-6, "dueling_net_arch": [],
    "distributional": False, "n_quantiles": 50,
}
"""PCDQN's default of every ``algo`` key (the defaults of ``PCDQN.__init__`` and of its policy's
``net_arch``; a test holds them equal); the baselines take the ones they share."""


# ---------------------------------------------------------------------------- the two kinds
@dataclass(frozen=True, kw_only=True)
class Method:
    """What a grid's ``learner:`` names: an algorithm a grid builds and runs on a VecEnv.

    :param name: its name in grid files (``learner: NAME``).
    :param algorithm: ``"module:Class"`` of the SB3-style algorithm (it must take ``learn(total_trials=N)``).
    :param keys: the ``algo`` keys a grid file may set for it, each with its check.
    :param defaults: the value each of ``keys`` takes when a config does not set it.
    :param description: what it is, in a few words ("a pcdqn network").
    """

    name: str
    algorithm: str
    keys: Mapping[str, Check] = field(default_factory=dict)
    defaults: Mapping[str, Any] = field(default_factory=dict)
    description: str = ""
    has_network: ClassVar[bool] = False

    def algorithm_class(self) -> type[BaseAlgorithm]:
        """The algorithm class (imported on first use)."""
        return _resolve(self.algorithm)

    def default(self, key: str) -> Any:
        """The value ``algo`` key ``key`` takes when a config does not set it (a ``KeyError`` if it has none)."""
        return _copy(self.defaults[key])

    def build(self, algo: Mapping[str, Any], env: VecEnv, seed: int, device: str = "auto",
              tensorboard_log: str | None = None) -> BaseAlgorithm:
        """The algorithm with the run's ``algo`` keys on ``env``, seeded ``seed``, on ``device``."""
        kwargs = dict(algo)
        if "learning_rate" in kwargs:
            kwargs["learning_rate"] = learning_rate_of(kwargs["learning_rate"])
        return self.algorithm_class()("MlpPolicy", env, seed=seed, policy_kwargs={}, device=device,
                                      tensorboard_log=tensorboard_log, **kwargs)

    def pack_key(self, run: Mapping[str, Any]) -> Any:
        """Runs with the same key train together in one process; None: the run trains alone. ``run`` is
        the run's config as ``RunConfig.to_dict`` gives it."""
        return None


@dataclass(frozen=True, kw_only=True)
class Learner(Method):
    """A learner that trains a network.

    :param policy: ``"module:Class"`` of its policy, built alone by ``evaluate``.
    :param network: the policy's network keys with their defaults (what ``evaluate`` builds from a config).
    :param policy_keys: the network keys passed to the algorithm in ``policy_kwargs`` (always, with their
        defaults); the others go to the algorithm's own constructor.
    :param chains: the online network the network kwargs describe, as chains of layer widths from the
        observation to the outputs (``chains(task, network_kwargs)``; :mod:`.network_size` counts on them).
    :param weights: a regular expression every tensor name of its saved ``policy.pth`` matches.
    :param pack: ``"module:Class"`` of the algorithm that trains several seeds of one config together in one
        process, bit for bit as each trains alone (:class:`~sb3_pcdqn.dqn.packed.PackedPCDQN`; built by
        :func:`~sb3_pcdqn.experiments.running.runner.build_pack`), or None: its runs train one by one.
    """

    policy: str
    network: Mapping[str, Any]
    policy_keys: tuple[str, ...]
    chains: Callable[[MinefieldConfig, Mapping[str, Any]], list[list[int]]]
    weights: str
    pack: str | None = None
    has_network: ClassVar[bool] = True

    def policy_class(self) -> type[BasePolicy]:
        """The policy class (imported on first use)."""
        return _resolve(self.policy)

    def pack_class(self) -> type:
        """The class that trains a pack of its seeds (:attr:`pack`; imported on first use)."""
        if self.pack is None:
            raise ValueError(f"learner {self.name!r} does not pack: its seeds train one by one")
        return _resolve(self.pack)

    def build(self, algo: Mapping[str, Any], env: VecEnv, seed: int, device: str = "auto",
              tensorboard_log: str | None = None) -> BaseAlgorithm:
        """The algorithm with the run's ``algo`` keys (the registry's defaults for the rest) on ``env``,
        seeded ``seed``, on ``device``."""
        kwargs = {key: _copy(value) for key, value in self.defaults.items() if key not in self.policy_keys}
        kwargs.update(algo)
        if "learning_rate" in kwargs:
            kwargs["learning_rate"] = learning_rate_of(kwargs["learning_rate"])
        policy_kwargs = {key: _copy(kwargs.pop(key, self.network[key])) for key in self.policy_keys}
        return self.algorithm_class()("MlpPolicy", env, seed=seed, policy_kwargs=policy_kwargs, device=device,
                                      tensorboard_log=tensorboard_log, **kwargs)

    def pack_key(self, run: Mapping[str, Any]) -> Any:
        """Runs with the same key train together (:attr:`pack`): the run's config (``RunConfig.to_dict``)
        without its seed and id; None for a learner that does not pack."""
        if self.pack is None:
            return None
        data = {k: v for k, v in run.items() if k not in ("seed", "run_id")}
        return self.name, json.dumps(data, sort_keys=True, default=str)

    def network_kwargs(self, values: Mapping[str, Any]) -> dict[str, Any]:
        """The policy's network kwargs: the network keys of ``values`` (checked), defaults for the rest."""
        return {key: _copy(values.get(key, default)) for key, default in self.network.items()}

    def build_policy(self, observation_space: spaces.Space, action_space: spaces.Discrete,
                     network: Mapping[str, Any]) -> BasePolicy:
        """The policy alone (no optimizer steps will be taken), with ``network`` kwargs."""
        lr_schedule: Callable[[float], float] = lambda _: 0.0  # noqa: E731
        return self.policy_class()(observation_space, action_space, lr_schedule=lr_schedule, **network)


@dataclass(frozen=True, kw_only=True)
class Scripted(Method):
    """A baseline that acts by a fixed rule from the same observation or the full state (the planner
    ceiling): no network to evaluate, nothing learnt, no parameters saved, never packed."""


# ---------------------------------------------------------------------------- the networks' shapes
def _quantiles(kwargs: Mapping[str, Any]) -> int:
    return int(kwargs["n_quantiles"]) if kwargs.get("distributional") else 1


def dueling_chains(task: MinefieldConfig, kwargs: Mapping[str, Any]) -> list[list[int]]:
    """PCDQN's network: the trunk, then the Q head, the fused dueling head (advantages and value in one
    layer) or the two dueling streams; ``n_quantiles`` outputs per action when ``distributional``."""
    trunk = [task.obs_dim, *kwargs["net_arch"]]
    n = _quantiles(kwargs)
    out = task.n_actions * n
    if kwargs.get("dueling") and kwargs.get("dueling_net_arch"):
        return [trunk, [trunk[-1], *kwargs["dueling_net_arch"], out], [trunk[-1], *kwargs["dueling_net_arch"], n]]
    if kwargs.get("dueling"):
        return [trunk, [trunk[-1], out + n]]
    return [trunk, [trunk[-1], out]]


def q_chains(task: MinefieldConfig, kwargs: Mapping[str, Any]) -> list[list[int]]:
    """SB3's DQN network: the trunk and one Q-value per action."""
    return [[task.obs_dim, *kwargs["net_arch"], task.n_actions]]


def quantile_chains(task: MinefieldConfig, kwargs: Mapping[str, Any]) -> list[list[int]]:
    """QR-DQN's network: the trunk and ``n_quantiles`` outputs per action."""
    return [[task.obs_dim, *kwargs["net_arch"], task.n_actions * int(kwargs["n_quantiles"])]]


def _shared(keys: Mapping[str, Check]) -> dict[str, Any]:
    return {key: PCDQN_DEFAULTS[key] for key in keys}


_PCDQN_KEYS: dict[str, Check] = {
    **DQN_KEYS, **N_STEPS, "dueling": boolean(), "double_q": boolean(), "prioritized": boolean(),
    "alpha": real(0.0, math.inf), "beta_0": real(0.0, 1.0), "prio_eps": real(0.0, math.inf, open_low=True),
    "dueling_net_arch": layers(), "distributional": boolean(), **N_QUANTILES,
}
_SB3_DQN_KEYS: dict[str, Check] = {**DQN_KEYS, **N_STEPS}
_QRDQN_KEYS: dict[str, Check] = {**DQN_KEYS, **N_QUANTILES}

LEARNERS: dict[str, Method] = {
    entry.name: entry
    for entry in (
        Learner(
            name="pcdqn",
            algorithm="sb3_pcdqn.dqn.pcdqn:PCDQN",
            policy="sb3_pcdqn.dqn.policies:DuelingDQNPolicy",
            keys=_PCDQN_KEYS,
            defaults=_shared(_PCDQN_KEYS),
            network={"net_arch": list(DEFAULT_NET_ARCH), "dueling": True, "dueling_net_arch": [],
                     "distributional": False, "n_quantiles": 50},
            policy_keys=("net_arch", "dueling_net_arch"),
            chains=dueling_chains,
            weights=r"q_net(_target)?\.q_net\.(trunk|q|value|advantage)",
            description="a pcdqn network",
            pack="sb3_pcdqn.dqn.packed:PackedPCDQN",
        ),
        Learner(
            name="sb3_dqn",
            algorithm="sb3_pcdqn.baselines.dqn:TrialDQN",
            policy="stable_baselines3.dqn.policies:DQNPolicy",
            keys=_SB3_DQN_KEYS,
            defaults=_shared(_SB3_DQN_KEYS),
            network={"net_arch": list(DEFAULT_NET_ARCH)},
            policy_keys=("net_arch",),
            chains=q_chains,
            weights=r"q_net(_target)?\.q_net\.\d",
            description="an sb3_dqn network",
        ),
        Learner(
            name="qrdqn",
            algorithm="sb3_pcdqn.baselines.qrdqn:TrialQRDQN",
            policy="sb3_contrib.qrdqn.policies:QRDQNPolicy",
            keys=_QRDQN_KEYS,
            defaults=_shared(_QRDQN_KEYS),
            network={"net_arch": list(DEFAULT_NET_ARCH), "n_quantiles": 50},
            policy_keys=("net_arch", "n_quantiles"),
            chains=quantile_chains,
            weights=r"quantile_net(_target)?\.",
            description="a qrdqn network",
        ),
        Scripted(
            name="planner",
            algorithm="sb3_pcdqn.baselines.planner:Planner",
            description="the planner baseline (no network)",
        ),
        Scripted(
            name="scripted",
            algorithm="sb3_pcdqn.baselines.scripted:ScriptedPolicy",
            description="the scripted baseline (a fixed rule of each agent's own observation; no network)",
        ),
    )
}


class AlgoKey(NamedTuple):
    """An ``algo`` key of the registry: its check, and the learners that take it (in registry order)."""

    check: Check
    learners: tuple[str, ...]


#: every ``algo`` key of any learner, by name
ALGO_SCHEMA: dict[str, AlgoKey] = {}


def _index_keys() -> None:
    ALGO_SCHEMA.clear()
    for learner in LEARNERS.values():
        for key, check in learner.keys.items():
            ALGO_SCHEMA[key] = AlgoKey(check, tuple(n for n, other in LEARNERS.items() if key in other.keys))


def check_algo(key: Any, value: Any, learner: str | None = None) -> Any:
    """``value`` of ``algo`` key ``key`` as its check returns it (a float field's string read as a float),
    or a :class:`~sb3_pcdqn.errors.SettingError` (section ``"algo"``): an unknown key, a key ``learner``
    does not take (with a learner), a value outside the key's range."""
    if not isinstance(key, str) or key not in ALGO_SCHEMA:
        known = ", ".join(ALGO_SCHEMA)
        raise SettingError(f"unknown algo key {short_repr(key)}; known: {known}", keys=(str(key),), section="algo",
                           reason=f"unknown algo key; known: {known}")
    check, learners = ALGO_SCHEMA[key]
    if learner is not None and learner not in learners:
        raise SettingError(f"{key} does not apply to learner {learner!r} (it applies to {', '.join(learners)})",
                           keys=(key,), section="algo")
    return check.apply(key, value, section="algo")


def register(learner: Method) -> None:
    """Add ``learner`` to :data:`LEARNERS` (a plugin's learner; the package's own are listed above).

    Grid files, the runner, ``evaluate`` and the benchmarks then know it by its name. Raises
    ``ValueError`` for a name that is taken, or a key whose check differs from another learner's.
    """
    if learner.name in LEARNERS:
        raise ValueError(f"a learner named {learner.name!r} is registered already")
    for key, check in learner.keys.items():
        if key in ALGO_SCHEMA and ALGO_SCHEMA[key].check.text != check.text:
            raise ValueError(f"{learner.name}: algo key {key!r} allows {check.text}, other learners "
                             f"{ALGO_SCHEMA[key].check.text}")
    LEARNERS[learner.name] = learner
    _index_keys()


_index_keys()


def _resolve(target: str) -> Any:
    module, _, attribute = target.partition(":")
    return getattr(importlib.import_module(module), attribute)


def _copy(value: Any) -> Any:
    return list(value) if isinstance(value, list) else value
