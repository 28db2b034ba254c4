"""Trial budgets for SB3 off-policy learners: ``learn(total_trials=N)``.

The paper counts *trials* (world-episodes), not timesteps. :class:`TrialBudgetMixin` counts the
:class:`~sb3_pcdqn.envs.records.TrialRecord` s a :class:`~sb3_pcdqn.envs.vec_env.MinefieldVecEnv` emits (one per
finished trial), stops ``learn`` once the budget is reached, and runs the progress-driven schedules
(exploration, learning rate, PER's beta) on the share of trials done, so that they behave as with a
timestep budget. The progress display (:class:`LearnProgress`) then counts trials.

A trial budget needs an env that reports its trials; ``learn(total_trials=N)`` on any other VecEnv
(gymnasium's ``CartPole-v1``, the SuperSuit path from :mod:`~sb3_pcdqn.envs.minefield_v0`) raises a
``ValueError`` once some slot ends its second episode of that ``learn`` while no trial record has
appeared (see :meth:`TrialBudgetMixin.learn`), instead of running without end.

Whenever SB3 dumps its rollout logs, the learners also record the four outcome rates of the last
:data:`OUTCOME_WINDOW` finished trials (``rollout/success_rate``, ``rollout/hit_mine_rate``,
``rollout/collision_rate``, ``rollout/timeout_rate``; see :meth:`TrialBudgetMixin.dump_logs`).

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

from sb3_pcdqn.envs.core import OUTCOMES
from sb3_pcdqn.envs.records import TrialRecord, finished_trials, outcome_rates
from sb3_pcdqn.errors import DivergenceError

_NO_LIMIT = sys.maxsize // 4
#: the trials the logged outcome rates (``rollout/<outcome>_rate``) are taken over: the last 100, as SB3's
#: own episode statistics and :class:`LearnProgress`
OUTCOME_WINDOW = 100
#: the logger key of each outcome's rate; ``arrived`` keeps SB3's name, ``rollout/success_rate``
RATE_KEYS = {name: "rollout/success_rate" if name == "arrived" else f"rollout/{name}_rate" for name in OUTCOMES}
NO_TRIALS_MESSAGE = (
    "total_trials needs an env that reports finished trials in infos['trial'] (MinefieldVecEnv does); "
    "this env ended episodes without one: use total_timesteps"
)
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
    """Adds ``total_trials`` to an SB3 off-policy algorithm's ``learn`` (put it before the SB3 class), and the
    four outcome rates of the last :data:`OUTCOME_WINDOW` trials to its rollout logs (:meth:`dump_logs`)."""

    trials_done: int = 0
    _total_trials: int | None = None
    #: the last OUTCOME_WINDOW trial records (None until the first ``learn`` sets it up)
    _recent_trials: deque[TrialRecord] | None = None
    #: whether the env has reported a trial record since ``learn`` began
    _trials_reported: bool = False
    #: episodes each slot ended since ``learn`` began, counted until the first trial record
    _episodes_ended: np.ndarray | None = None
    #: add a :class:`DivergenceGuard` to every ``learn`` (off for learners that check their own loss)
    guard_divergence: ClassVar[bool] = True
    num_timesteps: int
    _current_progress_remaining: float
    ep_info_buffer: Any
    ep_success_buffer: Any
    logger: Any

    @property
    def total_trials(self) -> int | None:
        """The value of :attr:`trials_done` at which the current (or last) ``learn`` stops; None without a
        trial budget."""
        return self._total_trials

    @property
    def recent_trials(self) -> tuple[TrialRecord, ...]:
        """The records of the last :data:`OUTCOME_WINDOW` trials, oldest first (the logged rates' trials)."""
        return tuple(self._recent_trials or ())

    def _start_trial_window(self, reset: bool) -> None:
        """What a ``learn`` starts with: a fresh check that the env reports trials, and an empty window of
        trials where ``reset`` (as SB3 empties its episode statistics with ``reset_num_timesteps``)."""
        if reset or self._recent_trials is None:
            self._recent_trials = deque(maxlen=OUTCOME_WINDOW)
        self._trials_reported, self._episodes_ended = False, None

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "_recent_trials", "_trials_reported",  # type: ignore[misc]
                "_episodes_ended"]

    def _update_info_buffer(self, infos: list[dict[str, Any]], dones: np.ndarray | None = None) -> None:
        """SB3's episode statistics, plus the count and the window of finished trials; under a trial budget,
        raises ``ValueError`` when the env does not report trials (see :meth:`learn`)."""
        super()._update_info_buffer(infos, dones)  # type: ignore[misc]
        finished = finished_trials(infos)
        self.trials_done += len(finished)
        if self._recent_trials is None:
            self._recent_trials = deque(maxlen=OUTCOME_WINDOW)
        self._recent_trials.extend(finished)
        if finished:
            self._trials_reported = True
        elif self._total_trials is not None and not self._trials_reported and dones is not None:
            self._check_trials_reported(np.asarray(dones, dtype=bool))

    def _check_trials_reported(self, dones: np.ndarray) -> None:
        """Raise once a slot ends its second episode and still no trial record has come (rule in :meth:`learn`)."""
        if not dones.any():
            return
        if self._episodes_ended is None or self._episodes_ended.shape != dones.shape:
            self._episodes_ended = np.zeros(dones.shape, dtype=np.int64)
        self._episodes_ended += dones
        if int(self._episodes_ended.max()) >= 2:
            raise ValueError(NO_TRIALS_MESSAGE)

    def dump_logs(self) -> None:
        """SB3's rollout logs, plus the four outcome rates of the last :data:`OUTCOME_WINDOW` finished trials.

        Keys :data:`RATE_KEYS`: ``rollout/success_rate`` (the share of agents that arrived),
        ``rollout/hit_mine_rate``, ``rollout/collision_rate`` and ``rollout/timeout_rate``, each
        :func:`~sb3_pcdqn.envs.records.outcome_rates` of :attr:`recent_trials` (they add up to 1). Once a trial
        has ended, ``rollout/success_rate`` is this trial rate, not SB3's share of successes over the last
        agent episodes, so that the four rates cover the same agents. Before the first trial, and on an env
        without trial records, the logs are SB3's alone.
        """
        if not self._recent_trials:
            super().dump_logs()  # type: ignore[misc]
            return
        rates = outcome_rates(self._recent_trials)
        for name, key in RATE_KEYS.items():
            if name != "arrived":
                self.logger.record(key, rates[name])
        # SB3 records rollout/success_rate from ep_success_buffer and dumps at once: it gets the trial rate
        kept = self.ep_success_buffer
        self.ep_success_buffer = deque([rates["arrived"]])
        try:
            super().dump_logs()  # type: ignore[misc]
        finally:
            self.ep_success_buffer = kept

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
        :raises ValueError: under ``total_trials``, on the step where some slot of the env ends its second
            episode of this ``learn`` while no trial record (``infos[i]["trial"]``) has come yet: the env
            does not report trials, and ``learn`` would never stop. Gymnasium's ``CartPole-v1`` (every
            episode of a slot is its own) raises at a slot's second episode end; the SuperSuit VecEnv of the
            PettingZoo env (every slot of a world done together, one step after its trial) at the end of a
            world's second trial. A :class:`~sb3_pcdqn.envs.vec_env.MinefieldVecEnv` never raises, with any
            number of worlds and agents (``n_agents=1`` included): the first episode a slot ends is its
            agent's (or, when ``learn`` starts mid-trial, a padding stretch); after an agent's episode its
            slot is padding until the world's trial ends, and that padding episode ends on the step whose
            infos carry the trial's record. So no slot ends a second episode before a trial record has come.
            A slot's first episode end cannot decide alone: an agent that leaves the field before the rest
            of its world ends an episode without a record too.
        """
        if total_timesteps is None and total_trials is None:
            raise ValueError("learn needs total_timesteps or total_trials")
        for name, value in (("total_timesteps", total_timesteps), ("total_trials", total_trials)):
            if value is not None and (isinstance(value, bool) or not isinstance(value, (int, np.integer))
                                      or value < 1):
                raise ValueError(f"{name} must be a positive integer, got {value!r}")
        if reset_num_timesteps:
            self.trials_done = 0
        self._start_trial_window(reset_num_timesteps)
        self._total_trials = None if total_trials is None else int(total_trials) + self.trials_done
        callbacks: list[BaseCallback] = [DivergenceGuard()] if self.guard_divergence else []
        if self._total_trials is not None:
            callbacks.append(_StopAfterTrials())
        display = LearnProgress() if progress_bar else None
        if display is not None:  # one display for both budgets (SB3's own bar counts timesteps only)
            callbacks.append(display)
        if callbacks:
            given = [callback] if isinstance(callback, BaseCallback) else list(callback or [])  # type: ignore[arg-type]
            callback = CallbackList([*callbacks, *given])
        try:
            return super().learn(  # type: ignore[misc]
                total_timesteps=_NO_LIMIT if total_timesteps is None else total_timesteps,
                callback=callback,
                log_interval=log_interval,
                tb_log_name=tb_log_name or type(self).__name__,
                reset_num_timesteps=reset_num_timesteps,
                progress_bar=False,
            )
        except BaseException:
            if display is not None:  # end the display's line before the error is shown
                display.close()
            raise


    def _begin_trial_budget(self, total_trials: int, tb_log_name: str) -> None:
        """What ``learn(total_trials=...)`` sets up before its first step, for a trainer that steps the model
        itself (:class:`~sb3_pcdqn.dqn.packed.PackedPCDQN`): counters, the trial window, the budget, SB3's
        ``_setup_learn``."""
        self.trials_done = 0
        self._start_trial_window(True)
        self._total_trials = int(total_trials)
        self._setup_learn(_NO_LIMIT, None, True, tb_log_name, False)  # type: ignore[attr-defined]


class _StopAfterTrials(BaseCallback):
    """Stops ``learn`` once the model has counted its trial budget."""

    def _on_step(self) -> bool:
        model = self.model
        assert isinstance(model, TrialBudgetMixin) and model.total_trials is not None
        return model.trials_done < model.total_trials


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
        # a learner's budget, or the planner baseline's (not a TrialBudgetMixin, with a total_trials of its own)
        total_trials: int | None = getattr(model, "total_trials", None)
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
        self.close()

    def close(self) -> None:
        """End the display (once training started; again is harmless)."""
        progress = self.__dict__.get("progress")
        if progress is not None:
            progress.close()


class TrialRecorder(BaseCallback):
    """Collects the :class:`~sb3_pcdqn.envs.records.TrialRecord` of every trial that ends, in finishing order."""

    def __init__(self) -> None:
        super().__init__()
        self.records: list[TrialRecord] = []

    def _on_step(self) -> bool:
        self.records.extend(finished_trials(self.locals["infos"]))
        return True
