"""Dueling Q-network (Wang et al. 2016) as an SB3 DQN policy; ``"MlpPolicy"`` of PCDQN.

Architecture (paper Fig. 5): features -> shared trunk (``net_arch``, default one layer of 256 ReLU)
-> a value stream V(s) and an advantage stream A(s, a) (each ``dueling_net_arch`` hidden layers,
default none, then a linear output), combined by eq. 5 with the mean over the action dimension:

    Q(s, a) = V(s) + A(s, a) - mean_a' A(s, a')

With ``dueling=False`` the trunk feeds one linear layer to the Q-values: plain DQN on the same trunk.

With ``n_quantiles=N`` the network is distributional (QR-DQN, Dabney et al. 2018): every output is N
quantiles instead of one value (V and A per quantile with dueling, eq. 5 applied to each quantile),
:meth:`DuelingQNetwork.outputs` gives them (batch, A, N), and ``forward`` their mean, the Q-values,
so that SB3's ``predict`` and ``evaluate_policy`` act on expected values.
"""

from __future__ import annotations

from typing import Any

import torch as th
from gymnasium import spaces
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor, FlattenExtractor, create_mlp
from stable_baselines3.common.type_aliases import Schedule
from stable_baselines3.dqn.policies import DQNPolicy, QNetwork
from torch import nn

DEFAULT_NET_ARCH = [256]


def eq5_mixer(n_actions: int) -> th.Tensor:
    """M of eq. 5, (1 + A, A): row 0 all ones, rows 1.. the identity minus 1/A, so that
    ``(V, A(s, .)) M = V + A(s, .) - mean_a A(s, a)``."""
    return th.cat([th.ones(1, n_actions), th.eye(n_actions) - 1.0 / n_actions])


class DuelingHead(nn.Module):
    """Trunk + value and advantage streams, aggregated by eq. 5 (``dueling``) or a single linear head.

    With no hidden stream layers (the default) the two output layers are stored as one
    ``Linear(trunk, 1 + n_actions)``: row 0 is V, rows 1.. are A. That is the same function with the
    same parameters, evaluated in one matrix product instead of two, and eq. 5 is then one more:
    ``Q = (V, A) M`` with the (1 + n_actions) x n_actions matrix M of :func:`eq5_mixer`. With
    ``n_quantiles`` N, every output unit is N units (ordered output-major: unit ``k * N + i`` is
    quantile i of output k) and the result is (batch, n_actions, N).
    """

    def __init__(self, features_dim: int, n_actions: int, net_arch: list[int], dueling_net_arch: list[int],
                 activation_fn: type[nn.Module], dueling: bool, n_quantiles: int | None = None) -> None:
        super().__init__()
        self.dueling, self.n_actions = dueling, n_actions
        self.n_quantiles = n_quantiles
        N = n_quantiles or 1
        self.trunk = nn.Sequential(*create_mlp(features_dim, -1, net_arch, activation_fn))
        trunk_dim = net_arch[-1] if net_arch else features_dim
        self.fused = dueling and not dueling_net_arch
        if not dueling:
            self.q = nn.Linear(trunk_dim, n_actions * N)
        elif self.fused:
            self.value_advantage = nn.Linear(trunk_dim, (1 + n_actions) * N)
            self.register_buffer("mixer", eq5_mixer(n_actions), persistent=False)
        else:
            self.value = nn.Sequential(*create_mlp(trunk_dim, N, dueling_net_arch, activation_fn))
            self.advantage = nn.Sequential(*create_mlp(trunk_dim, n_actions * N, dueling_net_arch, activation_fn))

    def _shaped(self, out: th.Tensor, outputs: int) -> th.Tensor:
        """(batch, outputs * N) as (batch, outputs, N), or as it is without quantiles."""
        return out if self.n_quantiles is None else out.view(out.shape[0], outputs, self.n_quantiles)

    def streams(self, features: th.Tensor) -> tuple[th.Tensor, th.Tensor]:
        """V(s) (batch, 1[, N]) and A(s, .) (batch, n_actions[, N]); dueling heads only."""
        hidden = self.trunk(features)
        if self.fused:
            out = self._shaped(self.value_advantage(hidden), 1 + self.n_actions)
            return out[:, :1], out[:, 1:]
        return self._shaped(self.value(hidden), 1), self._shaped(self.advantage(hidden), self.n_actions)

    def forward(self, features: th.Tensor) -> th.Tensor:
        if not self.dueling:
            return self._shaped(self.q(self.trunk(features)), self.n_actions)
        if self.fused:
            mixer: th.Tensor = self.mixer  # type: ignore[assignment]  # a buffer
            out = self._shaped(self.value_advantage(self.trunk(features)), 1 + self.n_actions)
            return th.matmul(out, mixer) if self.n_quantiles is None else th.matmul(mixer.T, out)  # eq. 5
        value, advantage = self.streams(features)
        return value + advantage - advantage.mean(dim=1, keepdim=True)  # eq. 5


class DuelingQNetwork(QNetwork):
    """SB3 ``QNetwork`` whose ``q_net`` is a :class:`DuelingHead`."""

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Discrete,
        features_extractor: BaseFeaturesExtractor,
        features_dim: int,
        net_arch: list[int] | None = None,
        activation_fn: type[nn.Module] = nn.ReLU,
        normalize_images: bool = True,
        dueling: bool = True,
        dueling_net_arch: list[int] | None = None,
        n_quantiles: int | None = None,
    ) -> None:
        # QNetwork.__init__ would build (and draw weights for) a head we do not use: set it up directly
        BasePolicy.__init__(self, observation_space, action_space, features_extractor=features_extractor,
                            normalize_images=normalize_images)
        self.net_arch = list(DEFAULT_NET_ARCH if net_arch is None else net_arch)
        self.dueling_net_arch = list(dueling_net_arch or [])
        self.dueling = dueling
        self.activation_fn = activation_fn
        self.features_dim = features_dim
        self.n_quantiles = n_quantiles
        self.q_net = DuelingHead(features_dim, int(action_space.n), self.net_arch, self.dueling_net_arch,
                                 activation_fn, dueling, n_quantiles)  # type: ignore[assignment]

    def outputs(self, obs: th.Tensor | dict[str, th.Tensor]) -> th.Tensor:
        """The network's output: Q-values (batch, A), or quantiles (batch, A, N) with ``n_quantiles``."""
        return self.q_net(self.extract_features(obs, self.features_extractor))

    def forward(self, obs: th.Tensor | dict[str, th.Tensor]) -> th.Tensor:
        """Q-values (batch, A): the mean of the quantiles for a distributional network."""
        out = self.outputs(obs)
        return out if self.n_quantiles is None else out.mean(dim=-1)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(dueling=self.dueling, dueling_net_arch=self.dueling_net_arch, n_quantiles=self.n_quantiles)
        return data


class DuelingDQNPolicy(DQNPolicy):
    """DQN policy (online + target network, optimizer) built from :class:`DuelingQNetwork`.

    :param net_arch: shared trunk, default ``[256]``.
    :param dueling: value/advantage streams (eq. 5); False gives one linear head.
    :param dueling_net_arch: hidden layers of each stream, default none.
    :param distributional: the network outputs ``n_quantiles`` quantiles per action (QR-DQN).
    :param n_quantiles: N, with ``distributional``.
    Other parameters are SB3's ``DQNPolicy``'s.
    """

    q_net: DuelingQNetwork
    q_net_target: DuelingQNetwork

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Discrete,
        lr_schedule: Schedule,
        net_arch: list[int] | None = None,
        activation_fn: type[nn.Module] = nn.ReLU,
        features_extractor_class: type[BaseFeaturesExtractor] = FlattenExtractor,
        features_extractor_kwargs: dict[str, Any] | None = None,
        normalize_images: bool = True,
        optimizer_class: type[th.optim.Optimizer] = th.optim.Adam,
        optimizer_kwargs: dict[str, Any] | None = None,
        dueling: bool = True,
        dueling_net_arch: list[int] | None = None,
        distributional: bool = False,
        n_quantiles: int = 50,
    ) -> None:
        self.dueling = dueling
        self.dueling_net_arch = list(dueling_net_arch or [])
        if isinstance(n_quantiles, bool) or int(n_quantiles) != n_quantiles or n_quantiles < 1:
            raise ValueError(f"n_quantiles must be a positive integer, got {n_quantiles!r}")
        self.distributional, self.n_quantiles = bool(distributional), int(n_quantiles)
        super().__init__(
            observation_space,
            action_space,
            lr_schedule,
            list(DEFAULT_NET_ARCH if net_arch is None else net_arch),
            activation_fn,
            features_extractor_class,
            features_extractor_kwargs,
            normalize_images,
            optimizer_class,
            optimizer_kwargs,
        )

    def make_q_net(self) -> DuelingQNetwork:
        net_args = self._update_features_extractor(self.net_args, features_extractor=None)
        return DuelingQNetwork(**net_args, dueling=self.dueling, dueling_net_arch=self.dueling_net_arch,
                               n_quantiles=self.n_quantiles if self.distributional else None).to(self.device)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(dueling=self.dueling, dueling_net_arch=self.dueling_net_arch,
                    distributional=self.distributional, n_quantiles=self.n_quantiles)
        return data

    def set_training_mode(self, mode: bool) -> None:
        """Same effect as ``nn.Module.train(mode)`` on every module, without walking the tree each call."""
        modules = self.__dict__.get("_module_list")
        if modules is None:
            modules = self.__dict__["_module_list"] = list(self.modules())
        for module in modules:
            module.__dict__["training"] = mode  # what nn.Module.train sets, minus __setattr__'s checks


MlpPolicy = DuelingDQNPolicy
