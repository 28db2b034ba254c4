"""PCDQN's learner core: S models of one configuration along a leading seed axis, behind four calls.

An :class:`Engine` holds what S models learn with: their networks' parameters, gradients and Adam
state (:class:`~sb3_pcdqn.dqn.stacked.ModelStack`), their replay buffers with shared storage
(:class:`~sb3_pcdqn.dqn.replay.StackedReplay`), their exploration generators and action spaces. It is
driven through a small protocol, each call taking the rows (models) it concerns:

- :meth:`Engine.act`: epsilon-greedy actions of every slot (warm-up rows draw uniformly from their
  action space; greedy rows come from one stacked forward pass);
- :meth:`Engine.store`: one VecEnv step's transitions into each row's buffer;
- :meth:`Engine.train_round`: gradient steps, one stacked step of every row per round step:
  sample, targets, the head's loss (:mod:`sb3_pcdqn.dqn.heads`), its gradient by autograd, the
  network's backward (:mod:`sb3_pcdqn.dqn.networks`), clipping, Adam, priorities;
- :meth:`Engine.update_target`: the target networks' Polyak update.

Schedules (epsilon, learning rate, beta) stay with each model: the caller passes their current values
per row. :class:`~sb3_pcdqn.dqn.pcdqn.PCDQN` is the engine of one model (S = 1) seen as SB3's
``DQN``; :class:`~sb3_pcdqn.dqn.packed.PackedPCDQN` drives one engine for S seeds. Every operation on
the stacks acts on each row alone, so a model's numbers do not depend on the others: a seed trained
in a pack is bit for bit the seed trained alone (on CPU, ``tests/test_packed.py``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces

from sb3_pcdqn.dqn.heads import Batch, Head, head_for
from sb3_pcdqn.dqn.networks import Network, network_for
from sb3_pcdqn.dqn.replay import StackedReplay
from sb3_pcdqn.dqn.stacked import ModelStack, plain_adam
from sb3_pcdqn.dqn.trials import Q_LIMIT


@dataclass(frozen=True)
class Settings:
    """What an engine's models share: the update rule's switches and constants.

    :param double_q: double-DQN targets (a* by the online network).
    :param max_grad_norm: each model's gradient is clipped to this total norm.
    :param tau: Polyak coefficient of the target update (1: copy).
    """

    double_q: bool
    max_grad_norm: float
    tau: float


@dataclass
class Round:
    """What :meth:`Engine.train_round` did: each row's losses, one per step it took.

    A row whose loss is not finite or beyond :data:`Q_LIMIT` is not updated by that step and takes no
    further step in the round; its losses end with that value.
    """

    losses: dict[int, list[float]] = field(default_factory=dict)


def with_terminal_observations(new_obs: np.ndarray, dones: np.ndarray, infos: Sequence[dict]) -> np.ndarray:
    """The next observations to store: ``new_obs`` with each done slot's ``terminal_observation`` (as SB3's
    ``_store_transition``; a VecEnv's observation of a done slot is already the next episode's first)."""
    next_obs = np.array(new_obs, copy=True)
    for i in np.flatnonzero(dones).tolist():
        terminal = infos[i].get("terminal_observation")
        if terminal is not None:
            next_obs[i] = terminal
    return next_obs


class Engine:
    """S models' learning state and the four calls that drive it (see the module docstring).

    :param stack: parameters, gradients and Adam state.
    :param network: their forward and backward passes.
    :param head: the output's meaning and the loss.
    :param replay: their replay buffers.
    :param generators: each row's exploration generator (epsilon coins and random actions).
    :param action_spaces: each row's action space (warm-up actions: ``space.sample()``).
    :param settings: the update rule's switches.
    """

    def __init__(self, stack: ModelStack, network: Network, head: Head, replay: StackedReplay,
                 generators: Sequence[np.random.Generator], action_spaces: Sequence[spaces.Discrete],
                 settings: Settings) -> None:
        S = stack.n_models
        if not len(generators) == len(action_spaces) == len(replay.buffers) == S:
            raise ValueError(f"an engine of {S} models needs {S} generators, action spaces and buffers")
        self.stack, self.network, self.head, self.replay = stack, network, head, replay
        self.generators, self.action_spaces, self.settings = list(generators), list(action_spaces), settings
        self.n_models, self.n_actions = S, int(action_spaces[0].n)
        self.obs_shape = tuple(replay.buffers[0].obs_shape)

    @classmethod
    def of(cls, models: Sequence[Any], kernel: bool = True) -> Engine:
        """The engine of PCDQN ``models`` (one: bound to its own tensors; several: a pack of copies).

        Every model must have the same configuration (network, buffer, flags); ``kernel`` False trains
        with the autograd reference network even where the closed-form kernel applies.
        """
        first = models[0]
        policies = [model.policy for model in models]
        for policy in policies:
            if len(models) > 1 and not plain_adam(policy.optimizer):
                raise ValueError("packed models need torch.optim.Adam without weight decay, AMSGrad or maximize")
        if len(models) == 1:
            stack = ModelStack.bind(first.q_net, first.q_net_target, first.policy.optimizer)
        else:
            stack = ModelStack.stack(policies)
        n_quantiles = getattr(first.q_net, "n_quantiles", None)
        settings = Settings(bool(first.double_q), float(first.max_grad_norm), float(first.tau))
        return cls(stack, network_for(first.q_net, kernel), head_for(n_quantiles),
                   StackedReplay([model.replay_buffer for model in models]),
                   [model.explore_rng for model in models], [model.action_space for model in models], settings)

    # ------------------------------------------------------------------ acting
    def act(self, obs: np.ndarray, rows: Sequence[int], epsilons: Sequence[float],
            warmup: Sequence[bool]) -> np.ndarray:
        """Actions (S, n) of every row's n slots; rows not in ``rows`` get zeros.

        ``obs`` holds the S rows' observations one after the other ((S * n, ...) or (S, n, ...)). A
        ``warmup`` row draws each action with ``space.sample()``; another row draws one coin per slot
        (random action with probability ``epsilons[s]``, nothing drawn at epsilon 0) and the random
        actions of those that explore, then the greedy actions of the rest, from one stacked pass.
        """
        S = self.n_models
        x = np.asarray(obs).reshape(S, -1, *self.obs_shape)
        n = x.shape[1]
        actions = np.zeros((S, n), dtype=np.int64)
        draws: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        for s in rows:
            if warmup[s]:
                space = self.action_spaces[s]
                actions[s] = [space.sample() for _ in range(n)]
                continue
            if epsilons[s] <= 0.0:
                draws[s] = (np.zeros(n, dtype=bool), np.zeros(0, dtype=np.int64))
                continue
            rng = self.generators[s]
            coins = np.asarray(rng.random(n) < epsilons[s])
            k = int(np.count_nonzero(coins))
            randoms = rng.integers(0, self.n_actions, size=k) if k else np.zeros(0, dtype=np.int64)
            if k == n:  # no network pass for a row that explores everywhere
                actions[s] = randoms
            else:
                draws[s] = (coins, randoms)
        if draws:
            greedy = self.greedy(x)
            for s, (explore, randoms) in draws.items():
                actions[s] = greedy[s]
                actions[s, explore] = randoms
        return actions

    def greedy(self, obs: np.ndarray) -> np.ndarray:
        """argmax_a Q(s, a) (S, n) of every row's observations (S, n, ...) by its own online network."""
        with th.no_grad():
            x = th.as_tensor(obs, device=self.stack.device).float()
            q = self.head.q_values(self.network.forward(self.stack.online, x))
            return q.contiguous().argmax(dim=-1).cpu().numpy()  # (argmax over a strided axis is slow)

    # ------------------------------------------------------------------ storing
    def store(self, rows: Sequence[int], obs: np.ndarray, next_obs: np.ndarray, actions: np.ndarray,
              rewards: np.ndarray, dones: np.ndarray, infos: Sequence[dict]) -> None:
        """One VecEnv step of all S x n slots (row s: slots ``s * n ..``) into the buffers of ``rows``;
        ``next_obs`` holds each done slot's terminal observation (:func:`with_terminal_observations`)."""
        self.replay.store(rows, obs, next_obs, np.asarray(actions).reshape(-1), rewards, dones, infos)

    # ------------------------------------------------------------------ learning
    def train_round(self, rows: Sequence[int], gradient_steps: int, batch_size: int, lr: np.ndarray,
                    betas: np.ndarray) -> Round:
        """``gradient_steps`` gradient steps of every row in ``rows``, row s at learning rate ``lr[s]`` and
        IS exponent ``betas[s]`` (arrays over all S rows)."""
        active = list(rows)
        result = Round({s: [] for s in active})
        for _ in range(gradient_steps):
            if not active:
                break
            sampled, indices = self.replay.sample(active, batch_size, np.asarray(betas)[active])
            batch = self._cover(sampled, active)
            loss, errors = self._gradients(batch)
            values = loss.tolist()
            kept = []
            for i, s in enumerate(active):
                result.losses[s].append(values[s])
                if values[s] <= Q_LIMIT:  # NaN fails this too
                    kept.append(i)
            updated = [active[i] for i in kept]
            if updated:
                self.stack.clip_gradients(self.settings.max_grad_norm)
                self.stack.optimizer.step(lr, updated)
                self.replay.update_priorities(updated, indices[kept], errors.cpu().numpy()[updated])
            active = updated
        return result

    def _cover(self, sampled: Batch, active: list[int]) -> Batch:
        """The sampled minibatches of ``active`` as a batch of all S rows: a row that is not active gets
        a copy of an active row's (its results are dropped), so every stacked operation covers S rows."""
        if len(active) == self.n_models:
            return sampled
        where = np.zeros(self.n_models, dtype=np.int64)
        where[active] = np.arange(len(active))
        index = th.from_numpy(where).to(sampled.observations.device)
        return Batch(*(part[index] for part in sampled))

    def _gradients(self, batch: Batch) -> tuple[th.Tensor, th.Tensor]:
        """Each row's loss (S,) and priority errors (S, B); d loss / d parameters into the stack's buffers.

        The loss is the head's, differentiated by autograd with respect to the network's output; the
        network's backward (closed form or autograd) takes it from there.
        """
        stack, head = self.stack, self.head
        out, next_online, tape = self.network.forward_train(
            stack.online, batch.observations, batch.next_observations if self.settings.double_q else None)
        target = head.target(self.network.forward(stack.target, batch.next_observations), next_online, batch)
        with th.enable_grad():
            output = out.detach().requires_grad_(True)
            loss, errors = head.loss(head.chosen(output, batch.actions), target, batch.weights)
            (grad_out,) = th.autograd.grad(loss.sum(), output)
        self.network.backward(tape, grad_out, stack.grads)
        return loss.detach(), errors

    def update_target(self, rows: Sequence[int]) -> None:
        """Polyak update of the target networks of ``rows`` (``settings.tau``)."""
        self.stack.update_target(rows, self.settings.tau)

    def export(self, row: int, model: Any) -> None:
        """Write row ``row``'s networks and Adam state into ``model``'s policy (its own tensors)."""
        self.stack.export(row, model.policy)
