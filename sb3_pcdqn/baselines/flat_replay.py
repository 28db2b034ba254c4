"""The baselines' default replay buffer: every real transition stored once, no padding rows."""

from __future__ import annotations

from typing import Any

from sb3_pcdqn.dqn.buffers import PrioritizedReplayBuffer, sb3_n_step_warning_ignored


class FlatReplayMixin:
    """The baselines' default replay buffer: padding rows are never stored (put it before the SB3 class).

    SB3's own ``ReplayBuffer`` stores one row per VecEnv slot and step, so on the minefield VecEnv it
    would hold the padding rows of agents that have left the field (zero observations, ignored actions)
    and sample them. Without a ``replay_buffer_class`` of the user's, this mixin gives the algorithm
    :class:`~sb3_pcdqn.dqn.buffers.PrioritizedReplayBuffer` in uniform mode: every real transition
    stored once, flat, ``buffer_size`` of them, sampled uniformly with replacement (as SB3's buffer
    samples), n-step returns folded as SB3's ``NStepReplayBuffer`` folds them, and its sampler seeded
    with the model's seed. The batches have SB3's fields (``discounts`` included), so the algorithm's
    ``train`` is unchanged; PCDQN's buffer with every flag off is the same storage.
    """

    replay_buffer_class: Any
    replay_buffer_kwargs: dict[str, Any]
    replay_buffer: Any
    n_steps: int
    gamma: float
    seed: int | None

    def _setup_model(self) -> None:
        if self.replay_buffer_class is not None:  # the user's buffer: SB3's behaviour, padding included
            super()._setup_model()  # type: ignore[misc]
            return
        self.replay_buffer_class = PrioritizedReplayBuffer
        self.replay_buffer_kwargs = {"prioritized": False, "n_steps": self.n_steps, "gamma": self.gamma,
                                     **self.replay_buffer_kwargs}
        with sb3_n_step_warning_ignored():
            super()._setup_model()  # type: ignore[misc]
        self.replay_buffer.seed(self.seed)
