"""Trial budgets for SB3 off-policy learners: ``learn(total_trials=N)``.

The paper counts *trials* (world-episodes), not timesteps. :class:`TrialBudgetMixin` counts the
:class:`~sb3_pcdqn.envs.records.TrialRecord` s a :class:`~sb3_pcdqn.envs.vec_env.MinefieldVecEnv` emits (one per
finished trial), stops ``learn`` once the budget is reached, and runs the progress-driven schedules
(exploration, learning rate, PER's beta) on the share of trials done, so that they behave as with a
timestep budget. The progress display (:class:`LearnProgress`) then counts trials.

Mixed into :class:`~sb3_pcdqn.dqn.pcdqn.PCDQN` and into the external baselines of
:mod:`sb3_pcdqn.baselines` (SB3's ``DQN``, sb3-contrib's ``QRDQN``). Trials are read from a step's
infos with :func:`~sb3_pcdqn.envs.records.finished_trials`.
"""

from __future__ import annotations

import sys
from collections import deque
from typing import Any, ClassVar, TypeVar

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback, CallbackList
from stable_baselines3.common.type_aliases import MaybeCallback

from sb3_pcdqn.envs.records import TrialRecord, finished_trials, outcome_rates
from sb3_pcdqn.errors import DivergenceError

_NO_LIMIT = sys.maxsize // 4
SelfTrialBudget = TypeVar("SelfTrialBudget", bound="TrialBudgetMixin")


#: No reward of the minefield is more than a few units a step, so Q-values (at most that over 1 - gamma,
#: or times max_steps) and TD losses stay far below this unless training has diverged.
Q_LIMIT = 1e6


class DivergenceGuard(BaseCallback):
    """Stops ``learn`` with :class:`DivergenceError` once the Q-network has diverged.

    Every ``every`` calls it checks that the network's parameters are finite and that the Q-values
    (quantiles for QR-DQN) of the current observations are within :data:`Q_LIMIT` in magnitude.
    :class:`TrialBudgetMixin` adds one to every ``learn`` of the learners that do not check their loss
    themselves (SB3's ``DQN``, sb3-contrib's ``QRDQN``; PCDQN checks every loss).
    """

    def __init__(self, every: int = 500) -> None:
        super().__init__()
        self.every = every

    def _on_step(self) -> bool:
        if self.n_calls % self.every == 0:
            import torch as th

            model: Any = self.model
            if not all(bool(th.isfinite(p).all()) for p in model.policy.parameters()):
                raise DivergenceError(
                    f"non-finite Q-network parameters by timestep {model.num_timesteps}: the Q-network "
                    "diverged; lower the learning rate"
                )
            net = model.q_net if hasattr(model, "q_net") else model.quantile_net
            with th.no_grad():
                obs, _ = model.policy.obs_to_tensor(self.locals["new_obs"])
                largest = float(net(obs).abs().max())
            if not largest <= Q_LIMIT:
                raise DivergenceError(
                    f"Q-values up to {largest:.3g} (beyond {Q_LIMIT:g}) by timestep {model.num_timesteps}: "
                    "the Q-network diverged; lower the learning rate"
                )
        return True


class TrialBudgetMixin:
    """Adds ``total_trials`` to an SB3 off-policy algorithm's ``learn`` (put it before the SB3 class)."""

    trials_done: int = 0
    _total_trials: int | None = None
    #: add a :class:`DivergenceGuard` to every ``learn`` (off for learners that check their own loss)
    guard_divergence: ClassVar[bool] = True
    num_timesteps: int
    _current_progress_remaining: float
    ep_info_buffer: Any
    ep_success_buffer: Any

    def _update_info_buffer(self, infos: list[dict[str, Any]], dones: np.ndarray | None = None) -> None:
        """SB3's episode statistics, plus the count of finished trials."""
        super()._update_info_buffer(infos, dones)  # type: ignore[misc]
        self.trials_done += len(finished_trials(infos))

    def _update_current_progress_remaining(self, num_timesteps: int, total_timesteps: int) -> None:
        remaining = 1.0 - float(num_timesteps) / float(total_timesteps)
        if self._total_trials:
            remaining = min(remaining, 1.0 - self.trials_done / self._total_trials)
        self._current_progress_remaining = max(remaining, 0.0)

    def learn(
        self: SelfTrialBudget,
        total_timesteps: int | None = None,
        callback: MaybeCallback = None,
        log_interval: int = 4,
        tb_log_name: str | None = None,
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
        total_trials: int | None = None,
    ) -> SelfTrialBudget:
        """Train until ``total_timesteps`` transitions or ``total_trials`` trials, whichever comes first.

        :param progress_bar: show :class:`LearnProgress` (trials, or timesteps without a trial budget, and
            the running success rate): a bar on a terminal, plain lines elsewhere.
        :param total_trials: stop after this many finished trials (world-episodes).
        """
        if total_timesteps is None and total_trials is None:
            raise ValueError("learn needs total_timesteps or total_trials")
        for name, value in (("total_timesteps", total_timesteps), ("total_trials", total_trials)):
            if value is not None and (isinstance(value, bool) or not isinstance(value, (int, np.integer))
                                      or value < 1):
                raise ValueError(f"{name} must be a positive integer, got {value!r}")
        if reset_num_timesteps:
            self.trials_done = 0
        self._total_trials = None if total_trials is None else int(total_trials) + self.trials_done
        callbacks: list[BaseCallback] = [DivergenceGuard()] if self.guard_divergence else []
        if self._total_trials is not None:
            callbacks.append(_StopAfterTrials())
        if progress_bar:  # one display for both budgets (SB3's own bar counts timesteps only)
            callbacks.append(LearnProgress())
        if callbacks:
            given = [callback] if isinstance(callback, BaseCallback) else list(callback or [])  # type: ignore[arg-type]
            callback = CallbackList([*callbacks, *given])
        return super().learn(  # type: ignore[misc]
            total_timesteps=_NO_LIMIT if total_timesteps is None else total_timesteps,
            callback=callback,
            log_interval=log_interval,
            tb_log_name=tb_log_name or type(self).__name__,
            reset_num_timesteps=reset_num_timesteps,
            progress_bar=False,
        )


    def _begin_trial_budget(self, total_trials: int, tb_log_name: str) -> None:
        """What ``learn(total_trials=...)`` sets up before its first step, for a trainer that steps the model
        itself (:class:`~sb3_pcdqn.dqn.packed.PackedPCDQN`): counters, the budget, SB3's ``_setup_learn``."""
        self.trials_done = 0
        self._total_trials = int(total_trials)
        self._setup_learn(_NO_LIMIT, None, True, tb_log_name, False)  # type: ignore[attr-defined]


class _StopAfterTrials(BaseCallback):
    """Stops ``learn`` once the model has counted its trial budget."""

    def _on_step(self) -> bool:
        model = self.model
        assert isinstance(model, TrialBudgetMixin) and model._total_trials is not None
        return model.trials_done < model._total_trials


class LearnProgress(BaseCallback):
    """Progress of ``learn``: trials under a trial budget, else timesteps, with the running success rate.

    The success rate is the share of agents that arrived over the last :attr:`WINDOW` finished trials.
    Shown by :class:`~sb3_pcdqn.progress.Progress`: a bar on a terminal, plain lines elsewhere.
    ``learn(progress_bar=True)`` adds one (SB3's own bar, which needs ``rich``, is never used).

    :param desc: the start of each line (default: the learner's class name).
    """

    WINDOW = 100

    def __init__(self, desc: str | None = None) -> None:
        super().__init__()
        self.desc = desc
        self._recent: deque[TrialRecord] = deque(maxlen=self.WINDOW)

    def _on_training_start(self) -> None:
        from sb3_pcdqn.progress import Progress

        model = self.model
        total_trials: int | None = getattr(model, "_total_trials", None)
        self._by_trials = total_trials is not None
        if total_trials is not None:
            total, initial, unit = total_trials, getattr(model, "trials_done", 0), "trial"
        else:
            total, initial, unit = self.locals["total_timesteps"], model.num_timesteps, "step"
        self._trials = getattr(model, "trials_done", 0)  # counted here: the model counts a step's trials after it
        self.progress = Progress(total, unit, desc=self.desc or type(model).__name__, initial=initial)

    def _on_step(self) -> bool:
        finished = finished_trials(self.locals["infos"])
        status = None
        if finished:
            self._trials += len(finished)
            self._recent.extend(finished)
            status = f"success {outcome_rates(self._recent)['arrived']:.1%} (last {len(self._recent)} trials)"
        self.progress.update(self._trials if self._by_trials else self.model.num_timesteps, status)
        return True

    def _on_training_end(self) -> None:
        self.progress.close()


class TrialRecorder(BaseCallback):
    """Collects the :class:`~sb3_pcdqn.envs.records.TrialRecord` of every trial that ends, in finishing order."""

    def __init__(self) -> None:
        super().__init__()
        self.records: list[TrialRecord] = []

    def _on_step(self) -> bool:
        self.records.extend(finished_trials(self.locals["infos"]))
        return True
