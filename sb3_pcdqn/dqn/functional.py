"""PCDQN's gradient step as functions of tensors, for one model or S models stacked along a first axis.

``PCDQN.train`` and :class:`~sb3_pcdqn.dqn.packed.PackedPCDQN` (S seeds trained together) both run
:func:`gradient_step`; the update rule (double/max target, importance-weighted Huber loss, clipping,
Adam) exists once, here. Every tensor of a step has a leading model axis of size S (S = 1 for one
PCDQN), and every operation acts on each model's slice alone, so a model's numbers do not depend on
the other models in its stack.

What a step computes (README, "PCDQN"; ``B`` rows per model, ``A`` actions):

- the network of :class:`~sb3_pcdqn.dqn.policies.DuelingHead` with ReLU hidden layers and no stream
  layers: ``h_0 = x``, ``h_i = relu(h_{i-1} W_i^T + b_i)``, ``out = h_L W^T + b``, and Q = ``out``
  (``dueling=False``) or Q = ``out M`` with M the (1 + A) x A matrix of eq. 5, whose columns give
  ``Q(s, a) = V(s) + A(s, a) - mean_a' A(s, a')`` from ``out = (V, A(s, .))``;
- the target ``y = r + (1 - done) * discount * Q_target(s', a*)``, ``a*`` the online network's argmax
  (``double_q``) or the target's;
- the loss ``mean_b(w_b * Huber(y_b - Q(s_b, a_b)))`` (Huber with delta 1, as ``smooth_l1_loss``), its
  gradient written out by hand (``dL/dQ(s_b, a_b) = w_b * clip(Q - y, -1, 1) / B``) and propagated
  through the layers in closed form instead of by autograd: at these sizes a step is a few dozen small
  operator calls, and the fixed cost of each is what a step spends;
- gradient clipping to a total norm of ``max_grad_norm`` (over all of a model's parameters) and an Adam
  step, each on one flat (S, n_parameters) buffer.

The results equal autograd's and ``torch.optim.Adam``'s up to float rounding (``tests/test_functional.py``
compares them); they are not bit-identical to the autograd path, whose operations are ordered otherwise.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import torch as th
from torch.nn import functional as F


@dataclass(frozen=True)
class Layout:
    """Shape of a Q-network the closed-form step handles: ``hidden`` ReLU layers, then the head.

    :param sizes: layer widths from the input to the head's output, e.g. ``(35, 256, 10)``.
    :param dueling: the head's output is (V, A) mixed by eq. 5; otherwise it is Q.
    """

    sizes: tuple[int, ...]
    dueling: bool

    @property
    def n_actions(self) -> int:
        return self.sizes[-1] - 1 if self.dueling else self.sizes[-1]

    @property
    def shapes(self) -> list[tuple[int, ...]]:
        """Parameter shapes in order: W_1, b_1, ..., W_head, b_head (as ``nn.Linear`` stores them)."""
        out: list[tuple[int, ...]] = []
        for fan_in, fan_out in zip(self.sizes[:-1], self.sizes[1:]):
            out += [(fan_out, fan_in), (fan_out,)]
        return out

    @property
    def n_parameters(self) -> int:
        return sum(math.prod(shape) for shape in self.shapes)

    def mixer(self, device: th.device | str = "cpu") -> th.Tensor | None:
        """M of eq. 5, (1 + A, A): row 0 all ones, rows 1.. the identity minus 1/A (None without dueling)."""
        if not self.dueling:
            return None
        A = self.n_actions
        return th.cat([th.ones(1, A), th.eye(A) - 1.0 / A]).to(device)

    def picker(self, device: th.device | str = "cpu") -> th.Tensor:
        """Row a: the gradient of the head's output for a unit gradient on Q(s, a) (M^T, or the identity)."""
        mixer = self.mixer(device)
        return th.eye(self.n_actions, device=device) if mixer is None else mixer.T.contiguous()


class FlatModels:
    """S models' parameters (or their gradients, or an optimiser moment) in one (S, n) float32 buffer.

    ``views[j]`` is parameter j of every model, shaped (S, *shape) and sharing the buffer's memory;
    ``columns`` are the same views with each bias shaped (S, out, 1), as the feature-major products use it.
    """

    def __init__(self, layout: Layout, flat: th.Tensor) -> None:
        if flat.dim() != 2 or flat.shape[1] != layout.n_parameters:
            raise ValueError(f"flat must be (S, {layout.n_parameters}), got {tuple(flat.shape)}")
        self.layout, self.flat = layout, flat
        self.views: list[th.Tensor] = []
        start = 0
        for shape in layout.shapes:
            size = math.prod(shape)
            self.views.append(flat[:, start:start + size].view(flat.shape[0], *shape))
            start += size
        self.columns = [v.unsqueeze(2) if v.dim() == 2 else v for v in self.views]

    @classmethod
    def zeros(cls, layout: Layout, n_models: int, device: th.device | str = "cpu") -> FlatModels:
        return cls(layout, th.zeros(n_models, layout.n_parameters, device=device))


class Batch(NamedTuple):
    """A minibatch of every model, each (S, B, ...): what the replay buffers sampled."""

    observations: th.Tensor
    actions: th.Tensor  # int64, (S, B, 1)
    next_observations: th.Tensor
    rewards: th.Tensor  # (S, B, 1)
    dones: th.Tensor
    discounts: th.Tensor
    weights: th.Tensor


class Step(NamedTuple):
    """What one gradient step reports per model: its loss (S,) and TD errors (S, B) (before the update)."""

    loss: th.Tensor
    td_error: th.Tensor


class Workspace:
    """Output buffers for a step's large intermediates (the hidden activations and their gradients), kept
    from one step to the next: at (S, 256, 2B) floats, allocating and freeing them every step costs more
    than some of the products that fill them. A buffer is made again when its shape changes."""

    def __init__(self) -> None:
        self._buffers: dict[str, th.Tensor] = {}

    def get(self, name: str, shape: tuple[int, ...], like: th.Tensor) -> th.Tensor:
        buffer = self._buffers.get(name)
        if buffer is None or buffer.shape != shape or buffer.dtype != like.dtype or buffer.device != like.device:
            buffer = self._buffers[name] = th.empty(shape, dtype=like.dtype, device=like.device)
        return buffer


def q_values(layout: Layout, params: Sequence[th.Tensor], x: th.Tensor, mixer: th.Tensor | None,
             keep: list[th.Tensor] | None = None, workspace: Workspace | None = None, name: str = "") -> th.Tensor:
    """Q-values (S, B, A) of inputs ``x`` (S, B, in); ``keep`` collects each layer's input for the backward.

    ``params`` are a :class:`FlatModels`' ``columns``. The layers run feature-major, ``h^T = W h^T + b``
    on (S, features, B) activations (faster for the narrow head than the row-major product); the kept
    inputs are in that layout. With a ``workspace``, the hidden activations are written to its buffers
    ``name + i`` (valid until the next call with that name).
    """
    last = len(params) // 2 - 1
    h = x.transpose(1, 2)
    for i in range(last + 1):
        if keep is not None:
            keep.append(h)
        if workspace is not None and i < last:
            out = workspace.get(f"{name}{i}", (h.shape[0], params[2 * i].shape[1], h.shape[2]), h)
            h = th.baddbmm(params[2 * i + 1], params[2 * i], h, out=out)
        else:
            h = th.baddbmm(params[2 * i + 1], params[2 * i], h)
        if i < last:
            h = h.relu_()
    return h.transpose(1, 2) if mixer is None else th.matmul(mixer.T, h).transpose(1, 2)


def td_loss(current: th.Tensor, next_target: th.Tensor, next_online: th.Tensor | None,
            batch: Batch) -> tuple[th.Tensor, th.Tensor, th.Tensor]:
    """The loss of ``current`` = Q(s, a) (..., B, 1), per model; returns (loss, td_error, target).

    ``next_online`` (the online network's Q(s', .)) picks a* for double DQN; None takes the target's max.
    The target is a constant (no gradient flows through it). Shared by the closed-form and autograd paths.
    """
    with th.no_grad():
        if next_online is not None:
            # argmax over a strided last axis (the feature-major layout) is 5x slower than over a copy
            next_q = next_target.gather(-1, next_online.contiguous().argmax(dim=-1, keepdim=True))
        else:
            next_q = next_target.amax(dim=-1, keepdim=True)
        target = th.addcmul(batch.rewards, (1.0 - batch.dones) * batch.discounts, next_q)
    td_error = target - current
    loss = (batch.weights * F.smooth_l1_loss(current, target, reduction="none")).mean(dim=(-2, -1))
    return loss, td_error, target


def loss_gradient(td_error: th.Tensor, weights: th.Tensor) -> th.Tensor:
    """d loss / d Q(s_b, a_b) of :func:`td_loss`: ``w_b * clip(-td_b, -1, 1) / B``."""
    return (-td_error).clamp_(-1.0, 1.0).mul_(weights).div_(td_error.shape[-2])


def backward(params: Sequence[th.Tensor], inputs: Sequence[th.Tensor], grad_out: th.Tensor,
             grads: Sequence[th.Tensor], workspace: Workspace | None = None) -> None:
    """Write d loss / d params into ``grads`` (a :class:`FlatModels`' ``columns``), given d loss / d head output.

    ``inputs`` are the layer inputs :func:`q_values` kept (feature-major, for the rows the loss saw); a
    hidden layer's output is the next layer's input, so its ReLU mask is ``inputs[i + 1] > 0``. With a
    ``workspace``, the hidden layers' gradients are written to its buffers ``"grad" + i``.
    """
    g = grad_out.transpose(1, 2)
    for i in range(len(params) // 2 - 1, -1, -1):
        th.bmm(g, inputs[i].transpose(1, 2), out=grads[2 * i])
        th.sum(g, dim=2, keepdim=True, out=grads[2 * i + 1])
        if i:
            weight = params[2 * i].transpose(1, 2)
            if workspace is None:
                g = _relu_backward(th.bmm(weight, g), inputs[i])
            else:
                out = workspace.get(f"grad{i}", (g.shape[0], weight.shape[1], g.shape[2]), g)
                g = _relu_backward(th.bmm(weight, g, out=out), inputs[i], out)


def _relu_backward(grad: th.Tensor, output: th.Tensor, out: th.Tensor | None = None) -> th.Tensor:
    """``grad * (output > 0)`` in one kernel (autograd's for ReLU; a compare and a multiply take 5x longer);
    ``out`` may be ``grad`` itself."""
    if out is None:
        return th.ops.aten.threshold_backward(grad, output, 0.0)
    return th.ops.aten.threshold_backward.grad_input(grad, output, 0.0, grad_input=out)


def clip_grad_norm(grads: th.Tensor, max_norm: float) -> th.Tensor:
    """Scale each model's gradient (row of ``grads``, (S, n)) to a norm of at most ``max_norm``; returns the norms.

    The coefficient is ``min(max_norm / (norm + 1e-6), 1)``, as in ``torch.nn.utils.clip_grad_norm_``.
    """
    norms = th.linalg.vector_norm(grads, dim=1)
    grads.mul_(th.clamp(max_norm / (norms + 1e-6), max=1.0).unsqueeze_(1))
    return norms


class Adam:
    """Adam (Kingma & Ba 2015, as ``torch.optim.Adam`` without weight decay) on flat (S, n) buffers.

    Each model (row) has its own step count and learning rate. The update is torch's fused CPU/GPU Adam
    kernel (``torch.optim.Adam(fused=True)`` runs the same), one call for all the rows that share a
    learning rate: ``m = b1 m + (1 - b1) g``, ``v = b2 v + (1 - b2) g^2``,
    ``p -= lr / (1 - b1^t) * m / (sqrt(v / (1 - b2^t)) + eps)``, elementwise, so a row's result does not
    depend on the others.

    :param params: the (S, n) parameters it updates in place.
    :param grads: the (S, n) buffer their gradients are written to.
    """

    def __init__(self, params: th.Tensor, grads: th.Tensor, betas: tuple[float, float] = (0.9, 0.999),
                 eps: float = 1e-8) -> None:
        self.params, self.grads = params, grads
        self.exp_avg, self.exp_avg_sq = th.zeros_like(params), th.zeros_like(params)
        self.steps = th.zeros(params.shape[0], dtype=th.float32, device=params.device)
        self.betas, self.eps = (float(betas[0]), float(betas[1])), float(eps)
        self._rows = [list(t.unbind(0)) for t in (params, grads, self.exp_avg, self.exp_avg_sq, self.steps)]

    def step(self, lr: np.ndarray, rows: np.ndarray | None = None) -> None:
        """One update of every row (or of ``rows``); ``lr`` (S,) holds each row's learning rate."""
        rates = np.asarray(lr, dtype=np.float64)
        if rows is None or len(rows) == len(rates):
            self.steps.add_(1.0)
            if (rates == rates[0]).all():  # one call for all rows (the usual case)
                self._fused(self._rows, float(rates[0]))
                return
            chosen = np.arange(len(rates))
        else:
            chosen = np.asarray(rows, dtype=np.int64)
            self.steps[th.from_numpy(chosen)] += 1.0
        for rate in np.unique(rates[chosen]):
            group = chosen[rates[chosen] == rate]
            self._fused([[part[i] for i in group] for part in self._rows], float(rate))

    def _fused(self, rows: list[list[th.Tensor]], lr: float) -> None:
        params, grads, exp_avg, exp_avg_sq, steps = rows
        th._fused_adam_(params, grads, exp_avg, exp_avg_sq, [], steps, lr=lr, beta1=self.betas[0],
                        beta2=self.betas[1], weight_decay=0.0, eps=self.eps, amsgrad=False, maximize=False)


def gradient_step(layout: Layout, online: FlatModels, target: FlatModels, grads: FlatModels, adam: Adam,
                  batch: Batch, lr: np.ndarray, double_q: bool, max_grad_norm: float,
                  mixer: th.Tensor | None, picker: th.Tensor, rows: np.ndarray | None = None,
                  workspace: Workspace | None = None) -> Step:
    """One gradient step of every model on its own minibatch; updates ``online`` and ``adam`` in place.

    ``adam`` updates ``online.flat`` from ``grads.flat``; with ``rows`` only those models are updated (the
    others' losses and TD errors are still computed).

    ``mixer`` and ``picker`` are ``layout.mixer()`` and ``layout.picker()``, made once by the caller; a
    ``workspace`` (:class:`Workspace`, kept by the caller) holds the large intermediates between steps.
    """
    with th.no_grad():
        S, B = batch.observations.shape[:2]
        next_target = q_values(layout, target.columns, batch.next_observations, mixer, None, workspace, "target")
        inputs: list[th.Tensor] = []
        if double_q:  # one pass of the online network over s and s' together
            pair = [batch.observations, batch.next_observations]
            if workspace is None:
                x = th.cat(pair, dim=1)
            else:
                x = th.cat(pair, dim=1, out=workspace.get("pair", (S, 2 * B, layout.sizes[0]), batch.observations))
            both = q_values(layout, online.columns, x, mixer, inputs, workspace, "online")
            q, next_online = both[:, :B], both[:, B:]
            inputs = [h[:, :, :B] for h in inputs]
        else:
            q = q_values(layout, online.columns, batch.observations, mixer, inputs, workspace, "online")
            next_online = None
        current = q.gather(-1, batch.actions)
        loss, td_error, _ = td_loss(current, next_target, next_online, batch)
        grad_q = loss_gradient(td_error, batch.weights)
        backward(online.columns, inputs, grad_q * picker[batch.actions.squeeze(-1)], grads.columns, workspace)
        clip_grad_norm(grads.flat, max_grad_norm)
        adam.step(lr, rows)
    return Step(loss, td_error.squeeze(-1))
