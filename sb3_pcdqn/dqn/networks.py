"""Forward and backward passes of S stacked Q-networks: autograd as the reference, one closed-form kernel.

A :class:`Network` evaluates S networks of one architecture on their own inputs, the stacked
parameters being :class:`~sb3_pcdqn.dqn.stacked.ModelStack` lists (S, *shape). Training needs two
calls: :meth:`~Network.forward_train` (the output on the sampled states, plus whatever the backward
needs) and :meth:`~Network.backward`, which turns d loss / d output into d loss / d parameters. The
loss itself is never seen here (:mod:`sb3_pcdqn.dqn.heads`).

- :class:`AutogradNetwork`, the reference, for every Q-network: the policy's own module evaluated with
  ``torch.func.functional_call`` under ``torch.func.vmap`` over the stacked parameters, and
  differentiated by autograd.
- :class:`MLPKernel`, for the default network only (:func:`mlp_layout`: flat observations, a ReLU
  trunk, the dueling or plain linear head of :class:`~sb3_pcdqn.dqn.policies.DuelingHead` with no
  stream layers): the same function as batched matrix products on (S, features, B) activations, and
  its backward written out (``dW_i = g_i h_{i-1}^T``, ``db_i = sum_b g_i``,
  ``g_{i-1} = (W_i^T g_i) * [h_{i-1} > 0]``). At these sizes a step is a few dozen small operator calls
  and autograd's bookkeeping costs as much as the products (``python -m benchmarks train``, the
  breakdown row); ``tests/test_networks.py`` checks it against the reference on random networks,
  batches and S.

:func:`network_for` picks the kernel where it applies and the reference otherwise.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import torch as th
from gymnasium import spaces
from stable_baselines3.common.torch_layers import FlattenExtractor
from torch import nn
from torch.func import functional_call, vmap

from sb3_pcdqn.dqn.policies import DuelingQNetwork, eq5_mixer


class Network(Protocol):
    """S networks' forward and backward passes (see the module docstring)."""

    def forward(self, params: Sequence[th.Tensor], x: th.Tensor) -> th.Tensor:
        """The output (S, B, ...) of the S networks ``params`` on ``x`` (S, B, D); no gradient."""
        ...

    def forward_train(self, params: Sequence[th.Tensor], x: th.Tensor,
                      x_next: th.Tensor | None) -> tuple[th.Tensor, th.Tensor | None, Any]:
        """The output on ``x`` (to be differentiated), the output on ``x_next`` (no gradient; None if
        not asked) and the tape :meth:`backward` needs."""
        ...

    def backward(self, tape: Any, grad_out: th.Tensor, grads: Sequence[th.Tensor]) -> None:
        """Write d loss / d params into ``grads`` (the stack's buffers), given d loss / d output (S, B, ...)."""
        ...


@dataclass(frozen=True)
class MLPLayout:
    """A network :class:`MLPKernel` runs: layer widths from the input to the linear head's output.

    :param sizes: e.g. ``(34, 256, 10)``: 34 inputs, one hidden layer of 256, a head of 10 outputs.
    :param n_actions: A.
    :param dueling: the head's output is (V, A(., a)) per quantile, mixed by eq. 5.
    :param n_quantiles: N quantiles per action (1 for Q-values, with no quantile axis in the output).
    :param distributional: the output has a quantile axis (S, B, A, N).
    """

    sizes: tuple[int, ...]
    n_actions: int
    dueling: bool
    n_quantiles: int = 1
    distributional: bool = False


def mlp_layout(q_net: nn.Module) -> MLPLayout | None:
    """The :class:`MLPLayout` of a :class:`~sb3_pcdqn.dqn.policies.DuelingQNetwork` the kernel covers, else None."""
    if not isinstance(q_net, DuelingQNetwork) or type(q_net.features_extractor) is not FlattenExtractor:
        return None
    space = q_net.observation_space
    if not isinstance(space, spaces.Box) or len(space.shape) != 1 or q_net.activation_fn is not nn.ReLU:
        return None
    if q_net.dueling_net_arch:
        return None
    A, N = int(q_net.action_space.n), q_net.n_quantiles or 1
    out = (A + 1 if q_net.dueling else A) * N
    return MLPLayout((int(space.shape[0]), *q_net.net_arch, out), A, q_net.dueling, N, bool(q_net.n_quantiles))


class MLPKernel:
    """The default network's passes as batched matrix products, with a closed-form backward."""

    def __init__(self, layout: MLPLayout, device: th.device | str = "cpu") -> None:
        self.layout = layout
        self.mixer = eq5_mixer(layout.n_actions).to(device) if layout.dueling else None
        self._columns: dict[tuple[int, ...], list[th.Tensor]] = {}
        self._mixers: dict[tuple[int, bool], th.Tensor] = {}

    def _mixer(self, S: int, transpose: bool) -> th.Tensor:
        """M^T (``transpose``) or M repeated for S models, (S, ., .) contiguous (made once per S): a batched
        product with it is one kernel, where broadcasting M against (S, ., .) costs an expand and a reshape."""
        key = (S, transpose)
        if key not in self._mixers:
            assert self.mixer is not None
            matrix = self.mixer.T if transpose else self.mixer
            self._mixers[key] = matrix.expand(S, *matrix.shape).contiguous()
        return self._mixers[key]

    def _params(self, params: Sequence[th.Tensor]) -> list[th.Tensor]:
        """The parameters with each bias as a (S, out, 1) column (views, made once per parameter list)."""
        key = tuple(id(p) for p in params)
        columns = self._columns.get(key)
        if columns is None:
            columns = self._columns[key] = [p if p.dim() == 3 else p.unsqueeze(-1) for p in params]
        return columns

    def _linear(self, params: list[th.Tensor], x: th.Tensor, keep: list[th.Tensor] | None) -> th.Tensor:
        """The layers on (S, B, D) inputs, feature-major: returns the head's output (S, out, B)."""
        h = x.transpose(1, 2)
        last = len(params) // 2 - 1
        for i in range(last + 1):
            if keep is not None:
                keep.append(h)
            h = th.baddbmm(params[2 * i + 1], params[2 * i], h)
            if i < last:
                h = h.relu_()
        return h

    def _mix(self, h: th.Tensor) -> th.Tensor:
        """Head output (S, out, B) to the network's output (S, B, A) or (S, B, A, N) (eq. 5 if dueling)."""
        S, _, B = h.shape
        L = self.layout
        if self.mixer is not None:  # rows (V, A_1..A_A) x N quantiles: Q = M^T (V, A) per quantile
            h = th.bmm(self._mixer(S, True), h.reshape(S, L.n_actions + 1, L.n_quantiles * B))
        if not L.distributional:
            return h.reshape(S, L.n_actions, B).transpose(1, 2)
        return h.reshape(S, L.n_actions, L.n_quantiles, B).permute(0, 3, 1, 2)

    def _unmix(self, grad_out: th.Tensor) -> th.Tensor:
        """d loss / d head output (S, out, B) from d loss / d network output (the transpose of :meth:`_mix`)."""
        L = self.layout
        S, B = grad_out.shape[:2]
        g = grad_out.permute(0, 2, 3, 1) if L.distributional else grad_out.transpose(1, 2)  # (S, A, [N,] B)
        g = g.reshape(S, L.n_actions, L.n_quantiles * B)
        if self.mixer is not None:
            g = th.bmm(self._mixer(S, False), g)
        return g.reshape(S, -1, B)

    def forward(self, params: Sequence[th.Tensor], x: th.Tensor) -> th.Tensor:
        with th.no_grad():
            return self._mix(self._linear(self._params(params), x, None))

    def forward_train(self, params: Sequence[th.Tensor], x: th.Tensor,
                      x_next: th.Tensor | None) -> tuple[th.Tensor, th.Tensor | None, Any]:
        with th.no_grad():
            columns, inputs = self._params(params), []  # type: list[th.Tensor], list[th.Tensor]
            B = x.shape[1]
            both = th.cat([x, x_next], dim=1) if x_next is not None else x  # one pass over s and s'
            out = self._mix(self._linear(columns, both, inputs))
            if x_next is None:
                return out, None, (columns, inputs)
            return out[:, :B], out[:, B:], (columns, [h[:, :, :B] for h in inputs])

    def backward(self, tape: Any, grad_out: th.Tensor, grads: Sequence[th.Tensor]) -> None:
        columns, inputs = tape
        with th.no_grad():
            g = self._unmix(grad_out)
            for i in range(len(columns) // 2 - 1, -1, -1):
                th.bmm(g, inputs[i].transpose(1, 2), out=grads[2 * i])
                th.sum(g, dim=2, out=grads[2 * i + 1])
                if i:
                    g = th.bmm(columns[2 * i].transpose(1, 2), g)
                    g.mul_(th.sign(inputs[i]))  # ReLU: no gradient where the unit was off (h >= 0: sign is the mask)


class _Outputs(nn.Module):
    """A Q-network's raw output as ``forward`` (``outputs`` where the network has it: quantiles, not means)."""

    def __init__(self, q_net: nn.Module) -> None:
        super().__init__()
        self.q_net = q_net

    def forward(self, obs: th.Tensor) -> th.Tensor:
        outputs = getattr(self.q_net, "outputs", None)
        return outputs(obs) if outputs is not None else self.q_net(obs)


class AutogradNetwork:
    """The reference: the policy's own module under ``torch.func.vmap``, differentiated by autograd.

    :param q_net: one of the S Q-networks (its buffers are used; its parameters are replaced per call).
    """

    def __init__(self, q_net: nn.Module) -> None:
        self.module = _Outputs(q_net)
        self.names = [f"q_net.{name}" for name, _ in q_net.named_parameters()]

        def one(params: tuple[th.Tensor, ...], x: th.Tensor) -> th.Tensor:
            return functional_call(self.module, dict(zip(self.names, params)), (x,))

        self._batched = vmap(one)

    def forward(self, params: Sequence[th.Tensor], x: th.Tensor) -> th.Tensor:
        with th.no_grad():
            return self._batched(tuple(params), x)

    def forward_train(self, params: Sequence[th.Tensor], x: th.Tensor,
                      x_next: th.Tensor | None) -> tuple[th.Tensor, th.Tensor | None, Any]:
        with th.enable_grad():
            out = self._batched(tuple(params), x)
        return out, (None if x_next is None else self.forward(params, x_next)), (out, list(params))

    def backward(self, tape: Any, grad_out: th.Tensor, grads: Sequence[th.Tensor]) -> None:
        out, params = tape
        found = th.autograd.grad(out, params, grad_out, allow_unused=True)
        with th.no_grad():
            for buffer, grad in zip(grads, found):
                if grad is None:
                    buffer.zero_()
                else:
                    buffer.copy_(grad)


def network_for(q_net: nn.Module, kernel: bool = True) -> Network:
    """:class:`MLPKernel` where it covers ``q_net`` (and ``kernel``), else the autograd reference."""
    layout = mlp_layout(q_net) if kernel else None
    if layout is None:
        return AutogradNetwork(q_net)
    return MLPKernel(layout, next(q_net.parameters()).device)
