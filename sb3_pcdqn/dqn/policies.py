"""Dueling Q-network (Wang et al. 2016) as an SB3 DQN policy; ``"MlpPolicy"`` of PCDQN.

Architecture (paper Fig. 5): features -> shared trunk (``net_arch``, default one layer of 256 ReLU)
-> a value stream V(s) and an advantage stream A(s, a) (each ``dueling_net_arch`` hidden layers,
default none, then a linear output), combined by eq. 5 with the mean over the action dimension:

    Q(s, a) = V(s) + A(s, a) - mean_a' A(s, a')

With ``dueling=False`` the trunk feeds one linear layer to the Q-values: plain DQN on the same trunk.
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

from sb3_pcdqn.dqn.functional import Layout

DEFAULT_NET_ARCH = [256]


class DuelingHead(nn.Module):
    """Trunk + value and advantage streams, aggregated by eq. 5 (``dueling``) or a single linear head.

    With no hidden stream layers (the default) the two output layers are stored as one
    ``Linear(trunk, 1 + n_actions)``: row 0 is V, rows 1.. are A. That is the same function with the
    same parameters, evaluated in one matrix product instead of two, and eq. 5 is then one more:
    ``Q = (V, A) M`` with the (1 + n_actions) x n_actions matrix M of
    :meth:`~sb3_pcdqn.dqn.functional.Layout.mixer` (the closed-form training step computes the same).
    """

    def __init__(self, features_dim: int, n_actions: int, net_arch: list[int], dueling_net_arch: list[int],
                 activation_fn: type[nn.Module], dueling: bool) -> None:
        super().__init__()
        self.dueling = dueling
        self.trunk = nn.Sequential(*create_mlp(features_dim, -1, net_arch, activation_fn))
        trunk_dim = net_arch[-1] if net_arch else features_dim
        self.fused = dueling and not dueling_net_arch
        if not dueling:
            self.q = nn.Linear(trunk_dim, n_actions)
        elif self.fused:
            self.value_advantage = nn.Linear(trunk_dim, 1 + n_actions)
            self.register_buffer("mixer", Layout((trunk_dim, 1 + n_actions), True).mixer(), persistent=False)
        else:
            self.value = nn.Sequential(*create_mlp(trunk_dim, 1, dueling_net_arch, activation_fn))
            self.advantage = nn.Sequential(*create_mlp(trunk_dim, n_actions, dueling_net_arch, activation_fn))

    def streams(self, features: th.Tensor) -> tuple[th.Tensor, th.Tensor]:
        """V(s) (batch, 1) and A(s, .) (batch, n_actions); dueling heads only."""
        hidden = self.trunk(features)
        if self.fused:
            out = self.value_advantage(hidden)
            return out[:, :1], out[:, 1:]
        return self.value(hidden), self.advantage(hidden)

    def forward(self, features: th.Tensor) -> th.Tensor:
        if not self.dueling:
            return self.q(self.trunk(features))
        if self.fused:
            mixer: th.Tensor = self.mixer  # type: ignore[assignment]  # a buffer
            return th.matmul(self.value_advantage(self.trunk(features)), mixer)  # eq. 5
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
    ) -> None:
        # QNetwork.__init__ would build (and draw weights for) a head we do not use: set it up directly
        BasePolicy.__init__(self, observation_space, action_space, features_extractor=features_extractor,
                            normalize_images=normalize_images)
        self.net_arch = list(DEFAULT_NET_ARCH if net_arch is None else net_arch)
        self.dueling_net_arch = list(dueling_net_arch or [])
        self.dueling = dueling
        self.activation_fn = activation_fn
        self.features_dim = features_dim
        self.q_net = DuelingHead(features_dim, int(action_space.n), self.net_arch, self.dueling_net_arch,
                                 activation_fn, dueling)  # type: ignore[assignment]

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(dueling=self.dueling, dueling_net_arch=self.dueling_net_arch)
        return data


class DuelingDQNPolicy(DQNPolicy):
    """DQN policy (online + target network, optimizer) built from :class:`DuelingQNetwork`.

    :param net_arch: shared trunk, default ``[256]``.
    :param dueling: value/advantage streams (eq. 5); False gives one linear head.
    :param dueling_net_arch: hidden layers of each stream, default none.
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
    ) -> None:
        self.dueling = dueling
        self.dueling_net_arch = list(dueling_net_arch or [])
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
        return DuelingQNetwork(**net_args, dueling=self.dueling, dueling_net_arch=self.dueling_net_arch).to(
            self.device
        )

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(dueling=self.dueling, dueling_net_arch=self.dueling_net_arch)
        return data

    def set_training_mode(self, mode: bool) -> None:
        """Same effect as ``nn.Module.train(mode)`` on every module, without walking the tree each call."""
        modules = self.__dict__.get("_module_list")
        if modules is None:
            modules = self.__dict__["_module_list"] = list(self.modules())
        for module in modules:
            module.__dict__["training"] = mode  # what nn.Module.train sets, minus __setattr__'s checks


MlpPolicy = DuelingDQNPolicy
