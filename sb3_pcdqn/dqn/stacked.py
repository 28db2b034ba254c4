"""The learnable state of S Q-networks along a leading seed axis: parameters, gradients and Adam state.

:class:`ModelStack` holds, for S models of one architecture, every parameter of the online and the
target network as one (S, *shape) tensor (row s: model s), a gradient buffer of the same shapes, and
Adam's moments and step counts. Two ways to build one:

- :meth:`ModelStack.bind` (S = 1): the tensors *are* one SB3 policy's, seen through a leading axis of
  size 1 (``param.unsqueeze(0)`` and the optimizer's ``state`` tensors): stepping the stack steps the
  policy's ``nn.Module`` s and its ``torch.optim.Adam`` state in place, so ``save``, ``load``,
  ``predict`` and ``evaluate_policy`` see the trained values with nothing to copy back;
- :meth:`ModelStack.stack` (a pack of seeds): copies of S policies' tensors in new (S, ...) storage;
  :meth:`ModelStack.export` copies one row back into its policy, into that policy's own tensors, so a
  saved seed holds its own numbers and nothing of the others.

:class:`StackedAdam` is Adam (Kingma & Ba 2015) as ``torch.optim.Adam(fused=True)`` runs it, through
torch's public functional ``torch.optim.adam.adam``; each row has its own step count and learning
rate, and the update is elementwise, so a row's result does not depend on the others.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
import torch as th
from torch.optim.adam import adam as adam_update

ALIGN = 64  # elements: a multiple of every CPU vector width torch's fused Adam runs (8 on AVX2, 16 on AVX-512)
_ADAM_OPTIONS_OFF = {"weight_decay": 0, "amsgrad": False, "maximize": False, "differentiable": False,
                     "decoupled_weight_decay": False}


def plain_adam(optimizer: th.optim.Optimizer) -> bool:
    """Whether ``optimizer`` is ``torch.optim.Adam`` with one parameter group and no option that
    :class:`StackedAdam` does not run (weight decay, AMSGrad, maximisation)."""
    if type(optimizer) is not th.optim.Adam or len(optimizer.param_groups) != 1:
        return False
    group = optimizer.param_groups[0]
    return all(group.get(key, off) == off for key, off in _ADAM_OPTIONS_OFF.items())


def _adam_state(optimizer: th.optim.Optimizer, param: th.Tensor) -> dict[str, th.Tensor]:
    """``optimizer.state[param]``, made as ``torch.optim.Adam`` makes it on its first step if it is empty."""
    state = optimizer.state[param]
    if not state:
        state["step"] = th.tensor(0.0, dtype=th.float32, device=param.device)
        state["exp_avg"] = th.zeros_like(param, memory_format=th.preserve_format)
        state["exp_avg_sq"] = th.zeros_like(param, memory_format=th.preserve_format)
    return state


class _Whole:
    """What :class:`StackedAdam` steps as whole (S, ...) tensors when every row steps together.

    The parameters whose rows are a whole number of ALIGN elements: the fused kernel then treats each element
    as it does in the row alone (the same vector lanes; a row of another length would cross from the kernel's
    scalar tail into its vector loop and round differently, so those stay row by row, in ``row_lists``).
    """

    def __init__(self, params: Sequence[th.Tensor], grads: Sequence[th.Tensor], exp_avg: Sequence[th.Tensor],
                 exp_avg_sq: Sequence[th.Tensor], table: th.Tensor, rows: Sequence[Sequence[list[th.Tensor]]]) -> None:
        aligned = [j for j, p in enumerate(params) if p[0].numel() % ALIGN == 0]
        unaligned = [j for j in range(len(params)) if j not in aligned]
        self.params, self.grads = [params[j] for j in aligned], [grads[j] for j in aligned]
        self.exp_avg, self.exp_avg_sq = [exp_avg[j] for j in aligned], [exp_avg_sq[j] for j in aligned]
        #: the other parameters' row views (params, grads, moments, step counts), every row, made once
        self.row_lists = [[row[k][j] for row in rows for j in unaligned] for k in range(5)]
        #: the step counts the whole tensors step with, set to the rows' common count before each step
        self.counters = [th.zeros((), dtype=th.float32, device=table.device) for _ in aligned]
        self.table, self.columns = table, th.as_tensor(aligned, dtype=th.long, device=table.device)
        self.ones = th.ones(len(rows), len(aligned), dtype=table.dtype, device=table.device)


class StackedAdam:
    """Adam on the rows of (S, *shape) tensors; each row has its own step count and learning rate.

    :param params: the parameters, each (S, *shape), updated in place.
    :param grads: their gradients, same shapes.
    :param exp_avg: first moments, same shapes.
    :param exp_avg_sq: second moments, same shapes.
    :param steps: ``steps[s][j]``, a 0-dim float32 tensor: row s's step count for parameter j.
    :param table: the (S, P) tensor the ``steps`` are views of, where they are (a pack's): then a step of every
        row at one count and one rate runs most parameters as whole (S, ...) tensors, in one fused call with
        the same numbers (see ``ALIGN``).
    """

    def __init__(self, params: Sequence[th.Tensor], grads: Sequence[th.Tensor], exp_avg: Sequence[th.Tensor],
                 exp_avg_sq: Sequence[th.Tensor], steps: Sequence[Sequence[th.Tensor]],
                 betas: tuple[float, float], eps: float, table: th.Tensor | None = None) -> None:
        S = params[0].shape[0]
        # row views made once: a view costs microseconds, and a step would otherwise make 5 x S x P of them
        self.rows = [([p[s] for p in params], [g[s] for g in grads], [m[s] for m in exp_avg],
                      [v[s] for v in exp_avg_sq], list(steps[s])) for s in range(S)]
        self.betas, self.eps = (float(betas[0]), float(betas[1])), float(eps)
        self.whole: _Whole | None = None
        if table is not None and S > 1 and bool((table == table[:, :1]).all()):
            self.whole = _Whole(params, grads, exp_avg, exp_avg_sq, table, self.rows)
            self.counts = table[:, 0].tolist()  # each row's step count, as the table holds it (no tensor read)

    def step(self, lr: np.ndarray, rows: Sequence[int]) -> None:
        """One update of ``rows``, row s at learning rate ``lr[s]`` (one kernel per distinct rate)."""
        rates = np.asarray(lr, dtype=np.float64)
        together = (self.whole is not None and len(rows) == len(self.rows) and len(set(self.counts)) == 1
                    and len({float(rates[s]) for s in rows}) == 1)
        with th.no_grad():
            if together:
                self._step_whole(float(rates[rows[0]]))
            else:
                self._step(rates, rows)
        if self.whole is not None:
            for s in rows:
                self.counts[s] += 1.0

    def _step_whole(self, rate: float) -> None:
        whole = self.whole
        assert whole is not None
        for counter in whole.counters:
            counter.fill_(self.counts[0])
        # the gradients are column blocks of one (S, total) buffer: strided as whole tensors, and the fused
        # kernel rounds strided inputs otherwise than contiguous ones, so they go in as contiguous copies
        grads = [g.contiguous() for g in whole.grads]
        rest = whole.row_lists
        adam_update(whole.params + rest[0], grads + rest[1], whole.exp_avg + rest[2], whole.exp_avg_sq + rest[3], [],
                    whole.counters + rest[4], fused=True, amsgrad=False, beta1=self.betas[0], beta2=self.betas[1],
                    lr=rate, weight_decay=0.0, eps=self.eps, maximize=False)
        whole.table.index_add_(1, whole.columns, whole.ones)

    def _step(self, rates: np.ndarray, rows: Sequence[int]) -> None:
        for rate in sorted({float(rates[s]) for s in rows}):
            group = [self.rows[s] for s in rows if float(rates[s]) == rate]
            lists: list[list[th.Tensor]] = [[t for row in group for t in row[k]] for k in range(5)]
            adam_update(lists[0], lists[1], lists[2], lists[3], [], lists[4], fused=True, amsgrad=False,
                        beta1=self.betas[0], beta2=self.betas[1], lr=rate, weight_decay=0.0, eps=self.eps,
                        maximize=False)


class PolicyOptimizer:
    """One policy's own optimizer (any ``torch.optim.Optimizer``) behind :class:`StackedAdam`'s ``step``:
    the stack's gradients become the parameters' ``.grad`` and the optimizer steps them (S = 1 only; its
    learning rate is the one SB3's ``_update_learning_rate`` set in its parameter groups)."""

    def __init__(self, optimizer: th.optim.Optimizer, params: Sequence[th.Tensor], grads: Sequence[th.Tensor]) -> None:
        self.optimizer, self.params, self.grads = optimizer, list(params), [g[0] for g in grads]

    def step(self, lr: np.ndarray, rows: Sequence[int]) -> None:
        if not rows:
            return
        for param, grad in zip(self.params, self.grads):
            param.grad = grad
        self.optimizer.step()


class ModelStack:
    """S models' online and target parameters, gradients and Adam state (see the module docstring).

    :param online: each online parameter, (S, *shape), in the Q-network's ``named_parameters`` order.
    :param target: the target network's, same order and shapes.
    :param exp_avg: Adam's first moments, same shapes.
    :param exp_avg_sq: Adam's second moments, same shapes.
    :param steps: ``steps[s][j]``: row s's Adam step count for parameter j (0-dim float32).
    :param betas: Adam's betas.
    :param eps: Adam's eps.
    """

    def __init__(self, online: list[th.Tensor], target: list[th.Tensor], exp_avg: list[th.Tensor],
                 exp_avg_sq: list[th.Tensor], steps: list[list[th.Tensor]], betas: tuple[float, float],
                 eps: float, optimizer: th.optim.Optimizer | None = None,
                 params: Sequence[th.Tensor] | None = None, table: th.Tensor | None = None) -> None:
        self.online, self.target, self.exp_avg, self.exp_avg_sq, self.steps = online, target, exp_avg, exp_avg_sq, steps
        self.n_models = online[0].shape[0]
        self.shapes = [tuple(p.shape[1:]) for p in online]
        sizes = [math.prod(shape) for shape in self.shapes]
        #: all gradients of a model in one row, so that its norm is one reduction
        self.grad_flat = th.zeros(self.n_models, sum(sizes), device=online[0].device)
        bounds = np.cumsum([0, *sizes]).tolist()
        self.grads = [self.grad_flat[:, a:b].view(self.n_models, *shape)
                      for a, b, shape in zip(bounds[:-1], bounds[1:], self.shapes)]
        #: the update: Adam on the rows, or (``optimizer`` given, S = 1) that policy's own optimizer
        self.optimizer: StackedAdam | PolicyOptimizer = (
            StackedAdam(online, self.grads, exp_avg, exp_avg_sq, steps, betas, eps, table) if optimizer is None
            else PolicyOptimizer(optimizer, params or [], self.grads))

    @property
    def device(self) -> th.device:
        return self.online[0].device

    @classmethod
    def bind(cls, q_net: th.nn.Module, q_net_target: th.nn.Module, optimizer: th.optim.Optimizer) -> ModelStack:
        """One policy's own tensors seen as a stack of one (S = 1): every update lands in the policy.

        An optimizer :class:`StackedAdam` does not run (another class, weight decay, AMSGrad, several
        groups) steps the policy itself (:class:`PolicyOptimizer`); the moments are then empty."""
        params = list(q_net.parameters())
        target = [p.unsqueeze(0) for p in q_net_target.parameters()]
        if not plain_adam(optimizer):
            empty: list[th.Tensor] = []
            return cls([p.unsqueeze(0) for p in params], target, empty, empty, [[]], (0.9, 0.999), 1e-8,
                       optimizer, params)
        states = [_adam_state(optimizer, p) for p in params]
        group = optimizer.param_groups[0]
        return cls([p.unsqueeze(0) for p in params], target,
                   [s["exp_avg"].unsqueeze(0) for s in states], [s["exp_avg_sq"].unsqueeze(0) for s in states],
                   [[s["step"] for s in states]], tuple(group["betas"]), float(group["eps"]))

    @classmethod
    def stack(cls, policies: Sequence[Any]) -> ModelStack:
        """Copies of S policies' tensors (``q_net``, ``q_net_target``, ``optimizer``) in new (S, ...) storage."""
        with th.no_grad():
            online = [th.stack(ps).requires_grad_(True) for ps in zip(*(p.q_net.parameters() for p in policies))]
            target = [th.stack(ps) for ps in zip(*(p.q_net_target.parameters() for p in policies))]
            states = [[_adam_state(p.optimizer, q) for q in p.q_net.parameters()] for p in policies]
            exp_avg = [th.stack(ms) for ms in zip(*([s["exp_avg"] for s in row] for row in states))]
            exp_avg_sq = [th.stack(vs) for vs in zip(*([s["exp_avg_sq"] for s in row] for row in states))]
            table = th.tensor([[float(s["step"]) for s in row] for row in states], dtype=th.float32,
                              device=online[0].device)
        group = policies[0].optimizer.param_groups[0]
        return cls(online, target, exp_avg, exp_avg_sq, [list(row.unbind(0)) for row in table],
                   tuple(group["betas"]), float(group["eps"]), table=table)

    def export(self, row: int, policy: Any) -> None:
        """Copy model ``row``'s parameters and Adam state into ``policy``'s own tensors (not views of the stack)."""
        with th.no_grad():
            for stacked, param in zip(self.online, policy.q_net.parameters()):
                param.copy_(stacked[row])
            for stacked, param in zip(self.target, policy.q_net_target.parameters()):
                param.copy_(stacked[row])
            for j, param in enumerate(policy.q_net.parameters()):
                state = _adam_state(policy.optimizer, param)
                state["step"] = self.steps[row][j].clone()
                state["exp_avg"].copy_(self.exp_avg[j][row])
                state["exp_avg_sq"].copy_(self.exp_avg_sq[j][row])

    def clip_gradients(self, max_norm: float) -> th.Tensor:
        """Scale each model's gradient to a total norm of at most ``max_norm`` (as ``clip_grad_norm_``:
        coefficient ``min(max_norm / (norm + 1e-6), 1)``); returns the norms before clipping, (S,)."""
        norms = th.linalg.vector_norm(self.grad_flat, dim=1)
        self.grad_flat.mul_(th.clamp(max_norm / (norms + 1e-6), max=1.0).unsqueeze_(1))
        return norms

    def update_target(self, rows: Sequence[int], tau: float) -> None:
        """Polyak update of the target rows ``rows``: ``target <- (1 - tau) target + tau online`` (SB3's
        ``polyak_update``, in the same two operations; tau = 1 copies)."""
        with th.no_grad():
            whole = len(rows) == self.n_models
            index = None if whole else th.as_tensor(list(rows), dtype=th.long, device=self.device)
            for online, target in zip(self.online, self.target):
                if whole:
                    target.mul_(1 - tau)
                    th.add(target, online, alpha=tau, out=target)
                else:
                    assert index is not None
                    blended = target[index].mul_(1 - tau).add_(online[index], alpha=tau)
                    target.index_copy_(0, index, blended)
