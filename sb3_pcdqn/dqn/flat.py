"""A PCDQN policy's networks and Adam state moved into flat buffers, so that :mod:`.functional` can step them.

:meth:`FlatPolicy.bind` copies the online and target networks' parameters into one (1, n) buffer each
and points every ``nn.Parameter`` at its slice (``param.data`` becomes a view), and does the same with
Adam's moments in ``policy.optimizer.state``. The modules, SB3's target update (``polyak_update``),
``state_dict`` / ``load_state_dict`` and saving then read and write the same memory the closed-form step
updates; only Adam's step count is kept here and written back by :meth:`FlatPolicy.sync_optimizer`.

Bound are policies whose Q-network :func:`layout_of` recognises and whose optimizer is ``torch.optim.Adam``
without weight decay, AMSGrad or maximisation; others train by autograd (``PCDQN.train``).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.torch_layers import FlattenExtractor
from torch import nn

from sb3_pcdqn.dqn.functional import Adam, Batch, FlatModels, Layout, Step, gradient_step
from sb3_pcdqn.dqn.policies import DuelingDQNPolicy, DuelingQNetwork

_ADAM_DEFAULTS_OFF = {"weight_decay": 0, "amsgrad": False, "maximize": False, "differentiable": False}


def layout_of(q_net: nn.Module) -> Layout | None:
    """The :class:`Layout` of a :class:`DuelingQNetwork` the closed-form step can run (None otherwise).

    It needs a flat Box observation read by ``FlattenExtractor``, ReLU hidden layers and no stream layers.
    """
    if not isinstance(q_net, DuelingQNetwork) or type(q_net.features_extractor) is not FlattenExtractor:
        return None
    space = q_net.observation_space
    if not isinstance(space, spaces.Box) or len(space.shape) != 1 or q_net.activation_fn is not nn.ReLU:
        return None
    if q_net.dueling_net_arch:
        return None
    n_actions = int(q_net.action_space.n)
    return Layout((int(space.shape[0]), *q_net.net_arch, n_actions + 1 if q_net.dueling else n_actions),
                  q_net.dueling)


def _plain_adam(optimizer: th.optim.Optimizer) -> bool:
    if type(optimizer) is not th.optim.Adam or len(optimizer.param_groups) != 1:
        return False
    group = optimizer.param_groups[0]
    return all(group.get(key, off) == off for key, off in _ADAM_DEFAULTS_OFF.items())


def _flatten_into(params: list[nn.Parameter], flat: FlatModels) -> None:
    """Copy ``params`` into model 0 of ``flat`` and make each parameter a view of its slice."""
    with th.no_grad():
        for param, view in zip(params, flat.views):
            view[0].copy_(param)
            param.data = view[0]


class FlatPolicy:
    """One policy (S = 1) bound to flat buffers; :meth:`step` runs :func:`~.functional.gradient_step`."""

    def __init__(self, policy: DuelingDQNPolicy, layout: Layout) -> None:
        self.policy, self.layout = policy, layout
        device = policy.device
        self.online = FlatModels.zeros(layout, 1, device)
        self.target = FlatModels.zeros(layout, 1, device)
        self.grads = FlatModels.zeros(layout, 1, device)
        self.params = list(policy.q_net.q_net.parameters())
        _flatten_into(self.params, self.online)
        _flatten_into(list(policy.q_net_target.q_net.parameters()), self.target)
        optimizer = policy.optimizer
        group = optimizer.param_groups[0]
        self.adam = Adam(self.online.flat, self.grads.flat, tuple(group["betas"]), float(group["eps"]))
        moments = [FlatModels(layout, self.adam.exp_avg), FlatModels(layout, self.adam.exp_avg_sq)]
        found = [optimizer.state.get(p) for p in self.params]
        state = [entry for entry in found if entry]
        if len(state) == len(self.params):  # Adam has stepped (or a saved state was loaded)
            self.adam.steps.fill_(float(state[0]["step"]))
            with th.no_grad():
                for j, entry in enumerate(state):
                    moments[0].views[j][0].copy_(entry["exp_avg"])
                    moments[1].views[j][0].copy_(entry["exp_avg_sq"])
        for j, param in enumerate(self.params):
            optimizer.state[param] = {
                "step": th.tensor(float(self.adam.steps[0])),  # kept current by sync_optimizer
                "exp_avg": moments[0].views[j][0],
                "exp_avg_sq": moments[1].views[j][0],
            }
        self.mixer, self.picker = layout.mixer(device), layout.picker(device)

    @classmethod
    def bind(cls, policy: Any) -> FlatPolicy | None:
        """Bind ``policy`` (None when its network or optimizer is one the closed-form step does not cover)."""
        if not isinstance(policy, DuelingDQNPolicy) or not _plain_adam(policy.optimizer):
            return None
        online, target = layout_of(policy.q_net), layout_of(policy.q_net_target)
        if online is None or online != target:
            return None
        return cls(policy, online)

    def step(self, batch: Batch, lr: float, double_q: bool, max_grad_norm: float) -> Step:
        """One gradient step on ``batch`` (each tensor (1, B, ...)) at learning rate ``lr``."""
        return gradient_step(self.layout, self.online, self.target, self.grads, self.adam, batch,
                             np.array([lr]), double_q, max_grad_norm, self.mixer, self.picker)

    def sync_optimizer(self) -> None:
        """Write Adam's step count into ``optimizer.state`` (its moments are views already)."""
        for param in self.params:
            self.policy.optimizer.state[param]["step"] = self.adam.steps[0].clone()
