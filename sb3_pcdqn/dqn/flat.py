"""PCDQN policies' networks and Adam state in flat buffers, so that :mod:`.functional` can step them.

:meth:`FlatPolicies.bind` copies the online and target networks' parameters of S policies into one
(S, n) buffer each (row s: policy s) and points every ``nn.Parameter`` at its slice (``param.data``
becomes a view), and does the same with Adam's moments in ``policy.optimizer.state``. The modules,
SB3's target update (``polyak_update``), ``state_dict`` / ``load_state_dict`` and saving then read and
write the same memory the closed-form step updates; only Adam's step counts are kept here and written
back by :meth:`FlatPolicies.sync_optimizer`.

Bound are policies whose Q-network :func:`layout_of` recognises and whose optimizer is ``torch.optim.Adam``
without weight decay, AMSGrad or maximisation; others train by autograd (``PCDQN.train``).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.torch_layers import FlattenExtractor
from torch import nn

from sb3_pcdqn.dqn.functional import Adam, Batch, FlatModels, Layout, Step, Workspace, gradient_step, q_values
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


def _flatten_into(params: list[nn.Parameter], flat: FlatModels, row: int) -> None:
    """Copy ``params`` into model ``row`` of ``flat`` and make each parameter a view of its slice."""
    with th.no_grad():
        for param, view in zip(params, flat.views):
            view[row].copy_(param)
            param.data = view[row]


class FlatPolicies:
    """S policies bound to the rows of flat buffers (S = 1 for one PCDQN; a pack of seeds otherwise).

    :meth:`step` runs :func:`~.functional.gradient_step` on all rows; :meth:`greedy` evaluates the S
    online networks on their slots' observations in one stacked pass.
    """

    def __init__(self, policies: Sequence[DuelingDQNPolicy], layout: Layout) -> None:
        self.policies, self.layout = list(policies), layout
        S, device = len(self.policies), self.policies[0].device
        self.online = FlatModels.zeros(layout, S, device)
        self.target = FlatModels.zeros(layout, S, device)
        self.grads = FlatModels.zeros(layout, S, device)
        self.params = [list(policy.q_net.q_net.parameters()) for policy in self.policies]
        group = self.policies[0].optimizer.param_groups[0]
        self.adam = Adam(self.online.flat, self.grads.flat, tuple(group["betas"]), float(group["eps"]))
        moments = [FlatModels(layout, self.adam.exp_avg), FlatModels(layout, self.adam.exp_avg_sq)]
        for row, policy in enumerate(self.policies):
            _flatten_into(self.params[row], self.online, row)
            _flatten_into(list(policy.q_net_target.q_net.parameters()), self.target, row)
            optimizer = policy.optimizer
            found = [optimizer.state.get(p) for p in self.params[row]]
            state = [entry for entry in found if entry]
            if len(state) == len(self.params[row]):  # Adam has stepped (or a saved state was loaded)
                self.adam.steps[row] = float(state[0]["step"])
                with th.no_grad():
                    for j, entry in enumerate(state):
                        moments[0].views[j][row].copy_(entry["exp_avg"])
                        moments[1].views[j][row].copy_(entry["exp_avg_sq"])
            for j, param in enumerate(self.params[row]):
                optimizer.state[param] = {
                    "step": self.adam.steps[row].clone(),  # kept current by sync_optimizer
                    "exp_avg": moments[0].views[j][row],
                    "exp_avg_sq": moments[1].views[j][row],
                }
        self.mixer, self.picker = layout.mixer(device), layout.picker(device)
        self.workspace = Workspace()

    @classmethod
    def bind(cls, policies: Sequence[Any]) -> FlatPolicies | None:
        """Bind ``policies`` (None when a network or optimizer is one the closed-form step does not cover,
        or when they differ in layout or Adam settings)."""
        layouts = set()
        for policy in policies:
            if not isinstance(policy, DuelingDQNPolicy) or not _plain_adam(policy.optimizer):
                return None
            layouts |= {layout_of(policy.q_net), layout_of(policy.q_net_target)}
        groups = {(tuple(p.optimizer.param_groups[0]["betas"]), p.optimizer.param_groups[0]["eps"]) for p in policies}
        layout = layouts.pop() if len(layouts) == 1 else None
        if layout is None or len(groups) != 1:
            return None
        return cls(policies, layout)

    def step(self, batch: Batch, lr: np.ndarray, double_q: bool, max_grad_norm: float,
             rows: np.ndarray | None = None) -> Step:
        """One gradient step on ``batch`` (each tensor (S, B, ...)), row s at learning rate ``lr[s]``.

        ``rows`` (default all) are the rows whose Adam state moves; the others keep theirs.
        """
        return gradient_step(self.layout, self.online, self.target, self.grads, self.adam, batch, lr, double_q,
                             max_grad_norm, self.mixer, self.picker, rows, self.workspace)

    def greedy(self, observations: np.ndarray) -> np.ndarray:
        """argmax_a Q(s, a) of every slot, (S, slots): row s of ``observations`` (S * slots, D) by network s."""
        S = len(self.policies)
        with th.no_grad():
            x = th.as_tensor(observations, device=self.online.flat.device).float().view(S, -1, self.layout.sizes[0])
            q = q_values(self.layout, self.online.columns, x, self.mixer, None, self.workspace, "greedy")
            return q.contiguous().argmax(dim=2).cpu().numpy()  # (argmax over a strided axis is slow)

    def sync_optimizer(self, row: int | None = None) -> None:
        """Write Adam's step counts into each ``optimizer.state`` (or policy ``row``'s; the moments are views)."""
        for r in range(len(self.policies)) if row is None else (row,):
            for param in self.params[r]:
                self.policies[r].optimizer.state[param]["step"] = self.adam.steps[r].clone()
