"""What a Q-network's output means and the loss that trains it, written once for S models stacked.

A *head* turns the network's output into greedy values, picks the taken action's part of it, builds
the bootstrapped target and scores the two. :class:`~sb3_pcdqn.dqn.engine.Engine` differentiates the
score with autograd, so a loss variant is one class here and nothing else (the network's backward,
:mod:`sb3_pcdqn.dqn.stacked`, only ever sees d loss / d output).

Every tensor has a leading model axis S and a batch axis B: the network's output is (S, B, A) for
:class:`ExpectedValue` and (S, B, A, N) for :class:`Quantiles`; the batch's rewards, dones, discounts
and IS weights are (S, B, 1). Each model's numbers come from its own slice only.

- :class:`ExpectedValue` (paper eq. 3-4; van Hasselt et al. 2016 for the double target):
  ``y = r + (1 - done) * discount * Q_target(s', a*)`` with ``a* = argmax_a Q_online(s', a)``
  (``double_q``) or ``argmax_a Q_target(s', a)``; the loss of a model is
  ``mean_b w_b * Huber(y_b - Q(s_b, a_b))`` (Huber with threshold 1), and the priority error is
  ``y_b - Q(s_b, a_b)``.
- :class:`Quantiles` (QR-DQN, Dabney et al. 2018): the output holds N quantiles theta_i(s, a) at the
  midpoints ``tau_i = (2 i + 1) / (2 N)``; Q is their mean. The target quantiles are
  ``y_j = r + (1 - done) * discount * theta_j^target(s', a*)`` (``a*`` as above, by mean value), and
  a sample's loss is ``sum_i mean_j |tau_i - 1{u_ij < 0}| * Huber(u_ij)`` with ``u_ij = y_j - theta_i``;
  the model's loss is the IS-weighted mean over the batch. Its priority error is that sample loss
  (there is no single TD error; the distributional PER variants use the loss).
"""

from __future__ import annotations

from typing import NamedTuple, Protocol

import torch as th
from torch.nn import functional as F


class Batch(NamedTuple):
    """A minibatch of every model, each (S, B, ...): what the replay buffers sampled."""

    observations: th.Tensor
    actions: th.Tensor  # int64, (S, B, 1)
    next_observations: th.Tensor
    rewards: th.Tensor  # (S, B, 1)
    dones: th.Tensor
    discounts: th.Tensor
    weights: th.Tensor


class Head(Protocol):
    """The meaning of a network's output and its loss (see the module docstring)."""

    def q_values(self, out: th.Tensor) -> th.Tensor:
        """Q(s, .) (S, B, A) from the network's output."""
        ...

    def chosen(self, out: th.Tensor, actions: th.Tensor) -> th.Tensor:
        """The output's part for the taken actions (S, B, K)."""
        ...

    def target(self, next_target: th.Tensor, next_online: th.Tensor | None, batch: Batch) -> th.Tensor:
        """The bootstrapped target (S, B, K) (no gradient); ``next_online`` None picks a* by the target net."""
        ...

    def loss(self, current: th.Tensor, target: th.Tensor, weights: th.Tensor) -> tuple[th.Tensor, th.Tensor]:
        """Each model's loss (S,) and each sample's priority error (S, B)."""
        ...


def _bootstrap(batch: Batch, next_value: th.Tensor) -> th.Tensor:
    """``r + (1 - done) * discount * next_value`` (rewards ... are (S, B, 1); next_value (S, B, K))."""
    return th.addcmul(batch.rewards, (1.0 - batch.dones) * batch.discounts, next_value)


class ExpectedValue:
    """Q-values as the output (S, B, A): DQN's Huber loss on the TD error."""

    def q_values(self, out: th.Tensor) -> th.Tensor:
        return out

    def chosen(self, out: th.Tensor, actions: th.Tensor) -> th.Tensor:
        return out.gather(-1, actions)

    def target(self, next_target: th.Tensor, next_online: th.Tensor | None, batch: Batch) -> th.Tensor:
        with th.no_grad():
            if next_online is None:
                next_q = next_target.amax(dim=-1, keepdim=True)
            else:  # argmax over a strided last axis is several times slower than over a copy
                next_q = next_target.gather(-1, next_online.contiguous().argmax(dim=-1, keepdim=True))
            return _bootstrap(batch, next_q)

    def loss(self, current: th.Tensor, target: th.Tensor, weights: th.Tensor) -> tuple[th.Tensor, th.Tensor]:
        huber = F.smooth_l1_loss(current, target, reduction="none")
        return (weights * huber).mean(dim=(-2, -1)), (target - current).squeeze(-1).detach()


class Quantiles:
    """N quantiles per action as the output (S, B, A, N): QR-DQN's quantile Huber loss."""

    def __init__(self, n_quantiles: int) -> None:
        if n_quantiles < 1:
            raise ValueError(f"n_quantiles must be >= 1, got {n_quantiles}")
        self.n_quantiles = int(n_quantiles)
        self._taus: dict[tuple[th.device, th.dtype], th.Tensor] = {}

    def taus(self, like: th.Tensor) -> th.Tensor:
        """The quantile midpoints ``(2 i + 1) / (2 N)``, shaped (N, 1) to broadcast over u_ij's rows."""
        key = (like.device, like.dtype)
        if key not in self._taus:
            N = self.n_quantiles
            self._taus[key] = ((2 * th.arange(N, dtype=like.dtype, device=like.device) + 1) / (2 * N)).view(N, 1)
        return self._taus[key]

    def q_values(self, out: th.Tensor) -> th.Tensor:
        return out.mean(dim=-1)

    def chosen(self, out: th.Tensor, actions: th.Tensor) -> th.Tensor:
        index = actions.unsqueeze(-1).expand(*actions.shape[:-1], 1, out.shape[-1])
        return out.gather(-2, index).squeeze(-2)

    def target(self, next_target: th.Tensor, next_online: th.Tensor | None, batch: Batch) -> th.Tensor:
        with th.no_grad():
            by = next_target if next_online is None else next_online
            best = self.q_values(by).argmax(dim=-1, keepdim=True)
            return _bootstrap(batch, self.chosen(next_target, best))

    def loss(self, current: th.Tensor, target: th.Tensor, weights: th.Tensor) -> tuple[th.Tensor, th.Tensor]:
        u = target.unsqueeze(-2) - current.unsqueeze(-1)  # (S, B, N_i, N_j): u_ij = y_j - theta_i
        huber = F.smooth_l1_loss(u, th.zeros_like(u), reduction="none")
        per_sample = ((self.taus(u) - (u.detach() < 0).to(u.dtype)).abs() * huber).mean(dim=-1).sum(dim=-1)
        return (weights.squeeze(-1) * per_sample).mean(dim=-1), per_sample.detach()


def head_for(n_quantiles: int | None) -> Head:
    """:class:`Quantiles` for a distributional network, else :class:`ExpectedValue`."""
    return ExpectedValue() if not n_quantiles else Quantiles(n_quantiles)
