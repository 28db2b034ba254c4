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
  run, priorities updated after every gradient step; off, uniform sampling with w = 1;
- ``distributional`` (with ``n_quantiles``): the network outputs N quantiles per action and learns
  them with QR-DQN's quantile Huber loss (Dabney et al. 2018; :class:`~sb3_pcdqn.dqn.heads.Quantiles`),
  with the same double target (a* by mean value), prioritized replay (priority: each sample's loss)
  and dueling (eq. 5 per quantile); acting is greedy on the mean.

``n_steps`` (SB3's n-step returns) combines with all of them: R is the n-step return and ``discount``
is gamma^k for the k rewards it holds. A timeout is not terminal: it bootstraps, as in SB3.

Exploration is epsilon-greedy per slot: each slot's action is random with probability epsilon (SB3's
DQN draws one coin for the whole batch of slots), from a generator seeded with the model's seed.

Training runs on :class:`~sb3_pcdqn.dqn.engine.Engine`, the learner core for S models, here with S = 1
and bound to this model's own networks, optimizer state and replay buffer: SB3's ``learn`` loop calls
it through ``_sample_action`` (act), ``_store_transition`` (store), ``train`` (train_round) and
``_on_step`` (the target update). :class:`~sb3_pcdqn.dqn.packed.PackedPCDQN` attaches S models to one
engine (:meth:`PCDQN.attach`) and drives it for all of them.

``learn`` can stop after a number of *trials* (world-episodes, counted from ``infos[i]["trial"]``) as
well as timesteps; schedules (exploration, learning rate, beta) then run on the share of trials done.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, ClassVar

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3 import DQN
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import GymEnv, Schedule
from stable_baselines3.common.utils import polyak_update

from sb3_pcdqn.dqn.buffers import PrioritizedReplayBuffer, sb3_n_step_warning_ignored
from sb3_pcdqn.dqn.engine import Engine, with_terminal_observations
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
    :param distributional: learn N quantiles per action (QR-DQN) instead of Q-values.
    :param n_quantiles: N, with ``distributional``.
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
        distributional: bool = False,
        n_quantiles: int = 50,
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
        if isinstance(n_quantiles, bool) or int(n_quantiles) != n_quantiles or n_quantiles < 1:
            raise ValueError(f"n_quantiles must be a positive integer, got {n_quantiles!r}")
        self.distributional, self.n_quantiles = bool(distributional), int(n_quantiles)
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
            self.policy_kwargs.setdefault("distributional", self.distributional)
            self.policy_kwargs.setdefault("n_quantiles", self.n_quantiles)
        elif self.dueling:
            raise ValueError(f"dueling=True needs a DuelingDQNPolicy, got policy {self.policy_class!r}")
        elif self.distributional:
            raise ValueError(f"distributional=True needs a DuelingDQNPolicy, got policy {self.policy_class!r}")
        if self.replay_buffer_class is None:
            self.replay_buffer_class = PrioritizedReplayBuffer
        if not issubclass(self.replay_buffer_class, PrioritizedReplayBuffer):
            raise ValueError(f"PCDQN needs a PrioritizedReplayBuffer (or a subclass), got {self.replay_buffer_class!r}")
        self.replay_buffer_kwargs = {
            "prioritized": self.prioritized, "alpha": self.alpha, "prio_eps": self.prio_eps,
            "n_steps": self.n_steps, "gamma": self.gamma, **self.replay_buffer_kwargs,
        }
        with sb3_n_step_warning_ignored():
            super()._setup_model()
        self.replay_buffer.seed(self.seed)
        #: the generator of the epsilon coins and random actions (seeded with the model's seed; not saved)
        self.explore_rng = np.random.default_rng(self.seed)
        self._engine: Engine | None = None
        self._row, self._own_engine = 0, False

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "explore_rng", "_engine", "_row", "_own_engine"]

    # ------------------------------------------------------------------ the engine
    @property
    def engine(self) -> Engine:
        """The engine this model learns on: its own (S = 1, bound to its tensors; made on first use), or
        the pack's it is attached to."""
        if self._engine is None:
            self._engine, self._row, self._own_engine = Engine.of([self]), 0, True
        return self._engine

    @property
    def row(self) -> int:
        """This model's row in :attr:`engine`."""
        return self._row

    def attach(self, engine: Engine, row: int) -> None:
        """Learn as row ``row`` of ``engine`` (a pack's, or one built otherwise, e.g. ``Engine.of([model],
        kernel=False)``) until :meth:`detach`."""
        self._engine, self._row, self._own_engine = engine, int(row), False

    def detach(self) -> None:
        """Take this model's row of the engine it is attached to into its own tensors, and learn alone again."""
        if self._engine is not None and self._engine.n_models > 1:
            self._engine.export(self._row, self)
        self._engine, self._row = None, 0

    def _setup_learn(self, *args: Any, **kwargs: Any) -> Any:
        out = super()._setup_learn(*args, **kwargs)
        if self._own_engine:
            self._engine = None  # bind again: the buffer, the modules or the optimizer may have been replaced
        return out

    def set_parameters(self, *args: Any, **kwargs: Any) -> None:
        super().set_parameters(*args, **kwargs)
        self._engine = None  # the optimizer's state was replaced: bind again on next use

    def load_replay_buffer(self, *args: Any, **kwargs: Any) -> None:
        super().load_replay_buffer(*args, **kwargs)
        self._engine = None

    # ------------------------------------------------------------------ SB3's hooks, on the engine
    def _sample_action(self, learning_starts: int, action_noise: Any = None,
                       n_envs: int = 1) -> tuple[np.ndarray, np.ndarray]:
        """The engine's actions for this model's slots (uniform during the warm-up, else epsilon-greedy)."""
        engine, row = self.engine, self._row
        flags = [False] * engine.n_models
        flags[row] = self.num_timesteps < learning_starts
        epsilons = [0.0] * engine.n_models
        epsilons[row] = self.exploration_rate
        assert isinstance(self._last_obs, np.ndarray), "PCDQN needs array observations"
        action = engine.act(self._last_obs, [row], epsilons, flags)[row]
        return action, action

    def _store_transition(self, replay_buffer: Any, buffer_action: np.ndarray, new_obs: Any, reward: np.ndarray,
                          dones: np.ndarray, infos: list[dict[str, Any]]) -> None:
        """Store one VecEnv step through the engine (padding rows dropped, timeouts bootstrap)."""
        if self._vec_normalize_env is not None:  # SB3's path normalizes and keeps the original observations
            super()._store_transition(replay_buffer, buffer_action, new_obs, reward, dones, infos)
            return
        engine = self.engine
        if engine.n_models > 1:
            raise RuntimeError("a model attached to a pack is stepped by the pack")
        assert isinstance(self._last_obs, np.ndarray), "PCDQN needs array observations"
        next_obs = with_terminal_observations(new_obs, dones, infos)
        engine.store([0], self._last_obs, next_obs, buffer_action, reward, dones, infos)
        self._last_obs = new_obs
        self._last_original_obs = new_obs

    def _on_step(self) -> None:
        """SB3's ``_on_step`` (target update every ``target_update_interval`` transitions, epsilon), with the
        target update done by the engine on this model's row."""
        self._n_calls += 1
        if self._n_calls % max(self.target_update_interval // self.n_envs, 1) == 0:
            self.engine.update_target([self._row])
            polyak_update(self.batch_norm_stats, self.batch_norm_stats_target, 1.0)
        self.exploration_rate = self.exploration_schedule(self._current_progress_remaining)
        self.logger.record("rollout/exploration_rate", self.exploration_rate)

    def train(self, gradient_steps: int, batch_size: int = 100) -> None:
        """Gradient steps of eq. 3-5 (module docstring) on the engine: :meth:`begin_training`,
        :meth:`~sb3_pcdqn.dqn.engine.Engine.train_round`, :meth:`end_training`."""
        engine, row = self.engine, self._row
        lr, beta = np.zeros(engine.n_models), np.zeros(engine.n_models)
        lr[row], beta[row] = self.begin_training()
        result = engine.train_round([row], gradient_steps, batch_size, lr, beta)
        self.end_training(gradient_steps, result.losses[row])

    def begin_training(self) -> tuple[float, float]:
        """Training mode, this round's learning rate and beta (set and returned). A model attached to a
        pack's engine leaves its modules as they are: they are not what trains until it detaches."""
        if self._engine is None or self._engine.n_models == 1:
            self.policy.set_training_mode(True)
        self._update_learning_rate(self.policy.optimizer)
        self.beta = self.beta_0 + (1.0 - self.beta_0) * (1.0 - self._current_progress_remaining)
        return float(self.policy.optimizer.param_groups[0]["lr"]), self.beta

    def end_training(self, gradient_steps: int, losses: Sequence[float]) -> None:
        """Count and log a round's steps; :class:`DivergenceError` if a loss is beyond :data:`Q_LIMIT` or
        not finite (the engine stops a row at such a loss, and does not apply that step)."""
        for i, loss in enumerate(losses):
            if not loss <= Q_LIMIT:  # NaN fails this too
                what = "non-finite loss" if not math.isfinite(loss) else f"loss beyond {Q_LIMIT:g}"
                raise DivergenceError(
                    f"{what} ({loss:.3g}) at gradient step {self._n_updates + i + 1} "
                    f"(timestep {self.num_timesteps}): the Q-network diverged; lower the learning rate"
                )
        self._n_updates += gradient_steps
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        self.logger.record("train/loss", sum(losses) / len(losses))
        self.logger.record("train/beta", self.beta)

    def predict(
        self,
        observation: np.ndarray | dict[str, np.ndarray],
        state: tuple[np.ndarray, ...] | None = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = False,
    ) -> tuple[np.ndarray, tuple[np.ndarray, ...] | None]:
        """Greedy actions, each replaced by a random one with probability epsilon unless deterministic.

        A batch of observations (n, *obs_shape) goes through the engine's stacked pass (the network is
        not evaluated when every row explores); anything else through the policy.
        """
        alone = self._engine is None or self._engine.n_models == 1
        if (not deterministic and alone and isinstance(observation, np.ndarray) and observation.ndim >= 2
                and tuple(observation.shape[1:]) == tuple(self.observation_space.shape or ())):
            return self.engine.act(observation, [0], [self.exploration_rate], [False])[0], state
        if deterministic or self.exploration_rate <= 0.0:
            return self.policy.predict(observation, state, episode_start, deterministic)
        action, state = self.policy.predict(observation, state, episode_start, deterministic)
        flat = np.array(action).reshape(-1)
        explore = self.explore_rng.random(len(flat)) < self.exploration_rate
        if explore.any():
            assert isinstance(self.action_space, spaces.Discrete)
            flat[explore] = self.explore_rng.integers(0, int(self.action_space.n), size=int(explore.sum()))
        return flat.reshape(np.shape(action)), state

    # ------------------------------------------------------------------ a pack's per-seed bookkeeping
    def begin_pack(self, total_trials: int, tb_log_name: str) -> None:
        """What ``learn(total_trials=...)`` sets up before its first step, for a pack that steps this model."""
        self._begin_trial_budget(total_trials, tb_log_name)

    def after_pack_step(self, new_obs: np.ndarray, dones: np.ndarray, infos: list[dict[str, Any]]) -> bool:
        """This model's share of a pack's VecEnv step, as ``learn`` does it after each step (SB3's
        ``collect_rollouts``: the trial budget's stop check, episode statistics, progress, ``_on_step``,
        a log dump every 4 episodes). False: the budget was reached before this step (nothing stored)."""
        self.num_timesteps += len(dones)
        if self._total_trials is not None and self.trials_done >= self._total_trials:
            return False
        self._update_info_buffer(infos, dones)
        self._last_obs = new_obs
        self._update_current_progress_remaining(self.num_timesteps, self._total_timesteps)
        self._on_step()
        for done in dones:
            if done:
                self._episode_num += 1
                if self._episode_num % 4 == 0:  # learn()'s default log_interval
                    self.dump_logs()
        return True
