"""The learner registry: what a learner is, in one place.

A grid's ``learner:`` names an entry of :data:`LEARNERS`. The entry answers everything the package
asks of a learner:

- config validation (grid files in :mod:`.grid_file` and :mod:`.config`, tune files in :mod:`.tune_config`,
  a saved model's config in :mod:`.saved_model`): the
  ``algo`` keys it accepts, each with its check (:data:`ALGO_SCHEMA` is the view by key);
- the runner and the benchmarks: :meth:`Learner.build`, the algorithm on a VecEnv;
- ``evaluate``: :meth:`Learner.build_policy` (the network alone, from the config, no optimizer),
  :meth:`Learner.network_kwargs` (its network's keys with their defaults), :meth:`Learner.algorithm_class`
  (``--trust`` loads through its ``load``), and :attr:`Learner.weights` (a pattern every tensor name of
  its saved ``policy.pth`` matches, to tell the user which learner a zip's weights belong to).

Adding a learner is adding one :class:`Learner` to :data:`LEARNERS` (or, from a plugin, one call of
:func:`register`). Classes are named as
``"module:attribute"`` and imported on first use, so that validating a config never imports a
baseline's library (sb3-contrib).

The baselines (``sb3_dqn``, ``qrdqn``) take PCDQN's default for every hyperparameter they share with it
(``pcdqn_defaults``), so that a comparison changes the algorithm only, and the same ``net_arch``.
"""

from __future__ import annotations

import importlib
import inspect
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from functools import cache
from typing import Any

from gymnasium import spaces
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.vec_env import VecEnv

from sb3_pcdqn.dqn.policies import DEFAULT_NET_ARCH
from sb3_pcdqn.experiments.checks import Check, boolean, integer, layers, real

#: the keyword arguments of SB3's ``DQN`` that every learner here takes (checks of a grid file's values)
DQN_KEYS: dict[str, Check] = {
    "learning_rate": real(0.0, math.inf, open_low=True),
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

# keys the builder sets itself: a grid file cannot set them, and PCDQN's defaults for them are not shared
_BUILDER_KEYS = ("self", "policy", "env", "seed", "policy_kwargs", "replay_buffer_class", "replay_buffer_kwargs",
                 "verbose", "device", "tensorboard_log", "_init_setup_model")


@dataclass(frozen=True)
class Learner:
    """One learner: how to build, validate, evaluate and recognise it.

    :param name: its name in grid files (``learner: NAME``).
    :param algorithm: ``"module:Class"`` of the SB3 algorithm trained (it must take ``learn(total_trials=N)``).
    :param policy: ``"module:Class"`` of its policy, built alone by ``evaluate``.
    :param keys: the ``algo`` keys a grid file may set for it, each with its check.
    :param network: the policy's network keys with their defaults (what ``evaluate`` builds from a config).
    :param policy_keys: the network keys passed to the algorithm in ``policy_kwargs`` (always, with their
        defaults); the others go to the algorithm's own constructor.
    :param weights: a regular expression every tensor name of its saved ``policy.pth`` matches.
    :param description: what its saved network is, in a sentence ("a pcdqn network").
    :param pcdqn_defaults: take PCDQN's default for every hyperparameter the algorithm shares with it.
    :param packs: the seeds of one config can train together in one process
        (:class:`~sb3_pcdqn.dqn.packed.PackedPCDQN`; :func:`~sb3_pcdqn.experiments.runner.run_pack`).
    :param has_network: it saves a network that ``evaluate`` can load (False for the planner baseline,
        which learns nothing and saves no parameters).
    """

    name: str
    algorithm: str
    policy: str
    keys: Mapping[str, Check]
    network: Mapping[str, Any]
    policy_keys: tuple[str, ...]
    weights: str
    description: str
    pcdqn_defaults: bool = False
    packs: bool = False
    has_network: bool = True

    def algorithm_class(self) -> type[BaseAlgorithm]:
        """The algorithm class (imported on first use)."""
        return _resolve(self.algorithm)

    def policy_class(self) -> type[BasePolicy]:
        """The policy class (imported on first use); a learner without a network has none."""
        if not self.has_network:
            raise ValueError(f"learner {self.name!r} has no network: it is a baseline that learns nothing")
        return _resolve(self.policy)

    def build(self, algo: Mapping[str, Any], env: VecEnv, seed: int, device: str = "auto",
              tensorboard_log: str | None = None) -> BaseAlgorithm:
        """The algorithm with the run's ``algo`` keys on ``env``, seeded ``seed``, on ``device``."""
        kwargs = dict(algo)
        kwargs.update(device=device, tensorboard_log=tensorboard_log)
        policy_kwargs = {key: _copy(kwargs.pop(key, self.network[key])) for key in self.policy_keys}
        cls = self.algorithm_class()
        if self.pcdqn_defaults:
            kwargs = {**_shared_pcdqn_defaults(cls), **kwargs}
        return cls("MlpPolicy", env, seed=seed, policy_kwargs=policy_kwargs, **kwargs)

    def network_kwargs(self, values: Mapping[str, Any]) -> dict[str, Any]:
        """The policy's network kwargs: the network keys of ``values`` (checked), defaults for the rest."""
        return {key: _copy(values.get(key, default)) for key, default in self.network.items()}

    def build_policy(self, observation_space: spaces.Space, action_space: spaces.Discrete,
                     network: Mapping[str, Any]) -> BasePolicy:
        """The policy alone (no optimizer steps will be taken), with ``network`` kwargs."""
        lr_schedule: Callable[[float], float] = lambda _: 0.0  # noqa: E731
        return self.policy_class()(observation_space, action_space, lr_schedule=lr_schedule, **network)


LEARNERS: dict[str, Learner] = {
    learner.name: learner
    for learner in (
        Learner(
            name="pcdqn",
            algorithm="sb3_pcdqn.dqn.pcdqn:PCDQN",
            policy="sb3_pcdqn.dqn.policies:DuelingDQNPolicy",
            keys={**DQN_KEYS, **N_STEPS, "dueling": boolean(), "double_q": boolean(), "prioritized": boolean(),
                  "alpha": real(0.0, math.inf), "beta_0": real(0.0, 1.0),
                  "prio_eps": real(0.0, math.inf, open_low=True), "dueling_net_arch": layers(),
                  "distributional": boolean(), **N_QUANTILES},
            network={"net_arch": list(DEFAULT_NET_ARCH), "dueling": True, "dueling_net_arch": [],
                     "distributional": False, "n_quantiles": 50},
            policy_keys=("net_arch", "dueling_net_arch"),
            weights=r"q_net(_target)?\.q_net\.(trunk|q|value|advantage)",
            description="a pcdqn network",
            packs=True,
        ),
        Learner(
            name="sb3_dqn",
            algorithm="sb3_pcdqn.baselines.dqn:TrialDQN",
            policy="stable_baselines3.dqn.policies:DQNPolicy",
            keys={**DQN_KEYS, **N_STEPS},
            network={"net_arch": list(DEFAULT_NET_ARCH)},
            policy_keys=("net_arch",),
            weights=r"q_net(_target)?\.q_net\.\d",
            description="an sb3_dqn network",
            pcdqn_defaults=True,
        ),
        Learner(
            name="qrdqn",
            algorithm="sb3_pcdqn.baselines.qrdqn:TrialQRDQN",
            policy="sb3_contrib.qrdqn.policies:QRDQNPolicy",
            keys={**DQN_KEYS, **N_QUANTILES},
            network={"net_arch": list(DEFAULT_NET_ARCH), "n_quantiles": 50},
            policy_keys=("net_arch", "n_quantiles"),
            weights=r"quantile_net(_target)?\.",
            description="a qrdqn network",
            pcdqn_defaults=True,
        ),
        Learner(
            name="planner",
            algorithm="sb3_pcdqn.baselines.planner:Planner",
            policy="",
            keys={},
            network={},
            policy_keys=(),
            weights=r"(?!)",  # it saves no tensors
            description="the planner baseline (no network)",
            has_network=False,
        ),
    )
}

#: every ``algo`` key of any learner: its check, and the learners that take it (in registry order)
ALGO_SCHEMA: dict[str, tuple[Check, tuple[str, ...]]] = {}


def _index_keys() -> None:
    ALGO_SCHEMA.clear()
    for learner in LEARNERS.values():
        for key, check in learner.keys.items():
            ALGO_SCHEMA[key] = (check, tuple(n for n, other in LEARNERS.items() if key in other.keys))


def register(learner: Learner) -> None:
    """Add ``learner`` to :data:`LEARNERS` (a plugin's learner; the package's own are listed above).

    Grid files, the runner, ``evaluate`` and the benchmarks then know it by its name. Raises
    ``ValueError`` for a name that is taken, or a key whose check differs from another learner's.
    """
    if learner.name in LEARNERS:
        raise ValueError(f"a learner named {learner.name!r} is registered already")
    for key, check in learner.keys.items():
        if key in ALGO_SCHEMA and ALGO_SCHEMA[key][0][1] != check[1]:
            raise ValueError(f"{learner.name}: algo key {key!r} allows {check[1]}, other learners "
                             f"{ALGO_SCHEMA[key][0][1]}")
    LEARNERS[learner.name] = learner
    _index_keys()


_index_keys()


def _resolve(target: str) -> Any:
    module, _, attribute = target.partition(":")
    return getattr(importlib.import_module(module), attribute)


def _copy(value: Any) -> Any:
    return list(value) if isinstance(value, list) else value


def shared_pcdqn_defaults(cls: type[BaseAlgorithm]) -> dict[str, Any]:
    """PCDQN's defaults of the hyperparameters ``cls`` also takes (not those the builder sets: policy,
    env, seed, policy and buffer kwargs, device, logging)."""
    return dict(_shared_pcdqn_defaults(cls))


@cache
def _shared_pcdqn_defaults(cls: type[BaseAlgorithm]) -> dict[str, Any]:
    pcdqn = LEARNERS["pcdqn"].algorithm_class()
    accepted = inspect.signature(cls.__init__).parameters
    return {k: p.default for k, p in inspect.signature(pcdqn.__init__).parameters.items()
            if p.default is not inspect.Parameter.empty and k in accepted and k not in _BUILDER_KEYS}
