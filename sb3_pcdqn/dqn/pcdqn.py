"""PCDQN: SB3's DQN with dueling heads, double-DQN targets and prioritized replay (paper section 3.1).

Each flag switches one extension; all are on by default and with all three off the algorithm is plain
DQN on the same (flat) buffer layout:

- ``dueling``: :class:`~sb3_pcdqn.dqn.policies.DuelingDQNPolicy` aggregates V and A by eq. 5;
- ``double_q``: the target action is chosen by the online network and valued by the target network,
  a* = argmax_a Q_online(s', a), y = R + discount * (1 - done) * Q_target(s', a*) (van Hasselt et al.
  2016; the paper's eq. 3 writes theta^- under the argmax, the online network is the standard choice);
  off, y uses max_a Q_target(s', a);
- ``prioritized``: :class:`~sb3_pcdqn.dqn.buffers.PrioritizedReplayBuffer` in proportional mode, the
  loss mean(w * Huber(delta)) with IS weights w, beta annealed linearly from ``beta_0`` to 1 over the
  run, priorities updated after every gradient step; off, uniform sampling with w = 1.

``n_steps`` (SB3's n-step returns) combines with all of them: R is the n-step return and ``discount``
is gamma^k for the k rewards it holds. A timeout is not terminal: it bootstraps, as in SB3.

Exploration is epsilon-greedy per slot: each slot's action is random with probability epsilon (SB3's
DQN draws one coin for the whole batch of slots), from a generator seeded with the model's seed.

``learn`` can stop after a number of *trials* (world-episodes, counted from ``infos[i]["trial"]``) as
well as timesteps; schedules (exploration, learning rate, beta) then run on the share of trials done.
"""

from __future__ import annotations

import contextlib
import math
from typing import Any, ClassVar

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3 import DQN
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import GymEnv, Schedule

from sb3_pcdqn.dqn.buffers import PrioritizedReplayBuffer, sb3_n_step_warning_ignored
from sb3_pcdqn.dqn.flat import FlatPolicies
from sb3_pcdqn.dqn.functional import Batch, td_loss
from sb3_pcdqn.dqn.policies import DuelingDQNPolicy
from sb3_pcdqn.dqn.trials import Q_LIMIT, TrialBudgetMixin
from sb3_pcdqn.errors import DivergenceError


class PCDQN(TrialBudgetMixin, DQN):
    """Pheromone Collaborative DQN's learner: dueling + double + prioritized DQN, parameter-shared.

    Every slot of a VecEnv (every agent of every world of
    :class:`~sb3_pcdqn.envs.vec_env.MinefieldVecEnv`) feeds one replay buffer and one network.

    :param policy: ``"MlpPolicy"`` (:class:`DuelingDQNPolicy`) or a policy class.
    :param env: the environment (a VecEnv, or anything SB3 can wrap).
    :param learning_rate: Adam learning rate, or a schedule of the remaining progress.
    :param buffer_size: replay capacity in transitions (padding transitions are never stored).
    :param learning_starts: transitions collected before learning starts.
    :param batch_size: minibatch size.
    :param tau: target-network update coefficient (1 = hard copy).
    :param gamma: discount factor.
    :param train_freq: collect this many VecEnv steps between trainings (or ``(n, "step")``).
    :param gradient_steps: gradient steps per training (-1: as many as VecEnv steps collected).
    :param n_steps: n of the n-step return.
    :param target_update_interval: copy to the target network every this many transitions.
    :param exploration_fraction: share of the run over which epsilon falls to its final value.
    :param exploration_initial_eps: initial epsilon.
    :param exploration_final_eps: final epsilon.
    :param max_grad_norm: gradient clipping norm.
    :param dueling: dueling heads (eq. 5).
    :param double_q: double-DQN targets.
    :param prioritized: proportional prioritized replay.
    :param alpha: priority exponent.
    :param beta_0: initial IS exponent, annealed to 1.
    :param prio_eps: added to |delta| in priorities.
    :param replay_buffer_class: defaults to :class:`PrioritizedReplayBuffer` (configured by the flags).
    :param replay_buffer_kwargs: extra keyword arguments of the buffer.
    :param stats_window_size: episodes in the rollout statistics.
    :param tensorboard_log: tensorboard folder (None: none).
    :param policy_kwargs: keyword arguments of the policy (``net_arch``, ``dueling_net_arch``, ...).
    :param verbose: 0, 1 or 2.
    :param seed: seeds torch, numpy, the env and the buffer's sampler.
    :param device: torch device.
    """

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {"MlpPolicy": DuelingDQNPolicy}
    guard_divergence: ClassVar[bool] = False  # train() checks every loss itself
    replay_buffer: PrioritizedReplayBuffer

    def __init__(
        self,
        policy: str | type[DuelingDQNPolicy],
        env: GymEnv | str,
        learning_rate: float | Schedule = 1.85e-3,  # tuned with the env knobs: reports/tune/best.yaml
        buffer_size: int = 100_000,
        learning_starts: int = 1_000,
        batch_size: int = 64,
        tau: float = 1.0,
        gamma: float = 0.99,
        train_freq: int | tuple[int, str] = 1,
        gradient_steps: int = 1,
        n_steps: int = 1,
        target_update_interval: int = 2_000,
        exploration_fraction: float = 0.3,
        exploration_initial_eps: float = 1.0,
        exploration_final_eps: float = 0.02,
        max_grad_norm: float = 10.0,
        dueling: bool = True,
        double_q: bool = True,
        prioritized: bool = True,
        alpha: float = 0.6,
        beta_0: float = 0.4,
        prio_eps: float = 1e-6,
        replay_buffer_class: type[PrioritizedReplayBuffer] | None = None,
        replay_buffer_kwargs: dict[str, Any] | None = None,
        stats_window_size: int = 100,
        tensorboard_log: str | None = None,
        policy_kwargs: dict[str, Any] | None = None,
        verbose: int = 0,
        seed: int | None = None,
        device: th.device | str = "auto",
        _init_setup_model: bool = True,
    ) -> None:
        if not 0.0 <= beta_0 <= 1.0:
            raise ValueError(f"beta_0 must be in [0, 1], got {beta_0!r}")
        self.dueling, self.double_q, self.prioritized = bool(dueling), bool(double_q), bool(prioritized)
        self.alpha, self.beta_0, self.prio_eps = float(alpha), float(beta_0), float(prio_eps)
        self.beta = self.beta_0
        policy_kwargs = dict(policy_kwargs or {})
        super().__init__(
            policy,
            env,
            learning_rate=learning_rate,
            buffer_size=buffer_size,
            learning_starts=learning_starts,
            batch_size=batch_size,
            tau=tau,
            gamma=gamma,
            train_freq=train_freq,
            gradient_steps=gradient_steps,
            replay_buffer_class=replay_buffer_class,
            replay_buffer_kwargs=replay_buffer_kwargs,
            optimize_memory_usage=False,
            n_steps=n_steps,
            target_update_interval=target_update_interval,
            exploration_fraction=exploration_fraction,
            exploration_initial_eps=exploration_initial_eps,
            exploration_final_eps=exploration_final_eps,
            max_grad_norm=max_grad_norm,
            stats_window_size=stats_window_size,
            tensorboard_log=tensorboard_log,
            policy_kwargs=policy_kwargs,
            verbose=verbose,
            seed=seed,
            device=device,
            _init_setup_model=False,
        )
        if _init_setup_model:
            self._setup_model()

    def _setup_model(self) -> None:
        if isinstance(self.policy_class, type) and issubclass(self.policy_class, DuelingDQNPolicy):
            self.policy_kwargs.setdefault("dueling", self.dueling)
        elif self.dueling:
            raise ValueError(f"dueling=True needs a DuelingDQNPolicy, got policy {self.policy_class!r}")
        if self.replay_buffer_class is None:
            self.replay_buffer_class = PrioritizedReplayBuffer
        folds_n_steps = issubclass(self.replay_buffer_class, PrioritizedReplayBuffer)
        if folds_n_steps:
            self.replay_buffer_kwargs = {
                "prioritized": self.prioritized, "alpha": self.alpha, "prio_eps": self.prio_eps,
                "n_steps": self.n_steps, "gamma": self.gamma, **self.replay_buffer_kwargs,
            }
        with sb3_n_step_warning_ignored() if folds_n_steps else contextlib.nullcontext():
            super()._setup_model()
        if isinstance(self.replay_buffer, PrioritizedReplayBuffer):
            self.replay_buffer.seed(self.seed)
        self._explore_rng = np.random.default_rng(self.seed)

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "_explore_rng", "_flat"]

    # ------------------------------------------------------------------ learning
    def _setup_learn(self, *args: Any, **kwargs: Any) -> Any:
        out = super()._setup_learn(*args, **kwargs)
        previous = self.__dict__.get("_flat")
        if previous is not None:
            previous.sync_optimizer()  # the new binding reads Adam's step count from the optimizer's state
        self._flat = FlatPolicies.bind([self.policy])  # every learn() rebinds: the modules may have been replaced
        return out

    def _flat_policy(self) -> FlatPolicies | None:
        """The policy bound to flat buffers (bound on first use), or None where autograd trains it."""
        if "_flat" not in self.__dict__:
            self._flat = FlatPolicies.bind([self.policy])
        return self._flat

    def set_parameters(self, *args: Any, **kwargs: Any) -> None:
        super().set_parameters(*args, **kwargs)
        self.__dict__.pop("_flat", None)  # the optimizer's state was replaced: bind again on next use

    def get_parameters(self) -> dict[str, dict]:
        flat = self.__dict__.get("_flat")
        if flat is not None:
            flat.sync_optimizer()
        return super().get_parameters()

    def train(self, gradient_steps: int, batch_size: int = 100) -> None:
        """Gradient steps of eq. 3-5 (module docstring): :func:`~sb3_pcdqn.dqn.functional.gradient_step`
        on the flat-bound policy, or the same loss (:func:`~sb3_pcdqn.dqn.functional.td_loss`) by autograd.

        :class:`~sb3_pcdqn.dqn.packed.PackedPCDQN` runs the same steps (the methods below) for S seeds.
        """
        lr = np.array([self._start_training()])
        flat = self._flat_policy()
        losses: list[float] = []
        for _ in range(gradient_steps):
            batch, indices = self._sample(batch_size)
            if flat is not None:
                step = flat.step(Batch(*(t.unsqueeze(0) for t in batch)), lr, self.double_q, self.max_grad_norm)
                value, td_error = float(step.loss.item()), step.td_error[0]
            else:
                value, td_error = self._autograd_step(batch)
            self._finish_step(value, td_error, indices, losses)
        self._finish_training(gradient_steps, losses)

    def _start_training(self) -> float:
        """Training mode, this round's learning rate (returned) and beta."""
        self.policy.set_training_mode(True)
        self._update_learning_rate(self.policy.optimizer)
        self.beta = self.beta_0 + (1.0 - self.beta_0) * (1.0 - self._current_progress_remaining)
        return float(self.policy.optimizer.param_groups[0]["lr"])

    def _sample(self, batch_size: int) -> tuple[Batch, np.ndarray]:
        """A minibatch (with IS weights for the current beta) and its buffer rows."""
        data = self.replay_buffer.sample(batch_size, env=self._vec_normalize_env, beta=self.beta)
        return Batch(data.observations, data.actions, data.next_observations, data.rewards, data.dones,
                     data.discounts, data.weights), data.indices

    def _finish_step(self, loss: float, td_error: th.Tensor, indices: np.ndarray, losses: list[float]) -> None:
        """Check a step's loss (:meth:`_check_loss`), then set the sampled rows' priorities."""
        self._check_loss(loss, losses)
        self.replay_buffer.update_priorities(indices, td_error.cpu().numpy())

    def _check_loss(self, loss: float, losses: list[float]) -> None:
        """Record a step's loss; :class:`DivergenceError` when it is beyond :data:`Q_LIMIT` or not finite."""
        losses.append(loss)
        if not loss <= Q_LIMIT:  # NaN fails this too
            what = "non-finite loss" if not math.isfinite(loss) else f"loss beyond {Q_LIMIT:g}"
            raise DivergenceError(
                f"{what} ({loss:.3g}) at gradient step {self._n_updates + len(losses)} "
                f"(timestep {self.num_timesteps}): the Q-network diverged; lower the learning rate"
            )

    def _finish_training(self, gradient_steps: int, losses: list[float]) -> None:
        self._n_updates += gradient_steps
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        self.logger.record("train/loss", sum(losses) / len(losses))
        self.logger.record("train/beta", self.beta)

    def _autograd_step(self, batch: Batch) -> tuple[float, th.Tensor]:
        """The step for policies :class:`FlatPolicies` does not bind: the same loss, autograd and the optimizer."""
        with th.no_grad():
            next_target = self.q_net_target(batch.next_observations)
            next_online = self.q_net(batch.next_observations) if self.double_q else None
        current = self.q_net(batch.observations).gather(1, batch.actions.long())
        loss, td_error, _ = td_loss(current, next_target, next_online, batch)
        value = float(loss.item())
        if value <= Q_LIMIT:
            self.policy.optimizer.zero_grad()
            loss.backward()
            th.nn.utils.clip_grad_norm_(self.policy.parameters(), self.max_grad_norm)
            self.policy.optimizer.step()
        return value, td_error.detach().reshape(-1)

    def predict(
        self,
        observation: np.ndarray | dict[str, np.ndarray],
        state: tuple[np.ndarray, ...] | None = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = False,
    ) -> tuple[np.ndarray, tuple[np.ndarray, ...] | None]:
        """Greedy actions, each replaced by a random one with probability epsilon unless deterministic.

        The network is not evaluated when every row explores.
        """
        fast = not deterministic and self._flat_bound(observation)
        if not fast and (deterministic or self.exploration_rate <= 0.0):
            return self.policy.predict(observation, state, episode_start, deterministic)
        assert isinstance(self.action_space, spaces.Discrete)
        vectorized = fast or self.policy.is_vectorized_observation(observation)
        first = next(iter(observation.values())) if isinstance(observation, dict) else observation
        rows = len(first) if vectorized else 1
        explore, randoms = self._explore_draws(rows)
        if randoms is not None and len(randoms) == rows:
            return (randoms if vectorized else randoms.reshape(())), state
        if fast:
            assert isinstance(observation, np.ndarray)
            action = self._greedy(observation)
            if randoms is not None:
                action[explore] = randoms
            return action, state
        action, state = self.policy.predict(observation, state, episode_start, deterministic)
        if randoms is not None:
            flat = np.array(action).reshape(-1)
            flat[explore] = randoms
            action = flat.reshape(np.shape(action))
        return action, state

    def _explore_draws(self, rows: int) -> tuple[np.ndarray, np.ndarray | None]:
        """Which of ``rows`` explore (probability epsilon each) and their random actions (None: none explores).

        Nothing is drawn at epsilon 0; the random actions are drawn only when some row explores.
        """
        assert isinstance(self.action_space, spaces.Discrete)
        if self.exploration_rate <= 0.0:
            return np.zeros(rows, dtype=bool), None
        explore = self._explore_rng.random(rows) < self.exploration_rate
        n_explore = int(np.count_nonzero(explore))
        if not n_explore:
            return explore, None
        return explore, self._explore_rng.integers(0, int(self.action_space.n), size=n_explore)

    def _flat_bound(self, observation: Any) -> bool:
        """Whether ``observation`` is a (n, obs_dim) array that :meth:`_greedy` can read."""
        flat = self.__dict__.get("_flat")
        return (flat is not None and isinstance(observation, np.ndarray) and observation.ndim == 2
                and observation.shape[1] == flat.layout.sizes[0])

    def _greedy(self, observation: np.ndarray) -> np.ndarray:
        """argmax_a Q(s, a) of every row through the flat-bound network (:func:`~.functional.q_values`)."""
        flat = self._flat
        assert flat is not None
        return flat.greedy(observation)[0]  # the stacked pass a pack runs, so a pack's actions are these
