"""S seeds of one PCDQN configuration trained together on one engine, each exactly as if alone.

:class:`PackedPCDQN` takes S :class:`~sb3_pcdqn.dqn.pcdqn.PCDQN` models (one per seed, each with its
own replay buffer, exploration and sampling generators, networks and Adam state) and one
:class:`~sb3_pcdqn.envs.vec_env.MinefieldVecEnv` whose worlds are the S seeds' worlds side by side
(a *seed group* each: ``seed=[seed_0, ..., seed_{S-1}]``, so every group draws the trials its seed
draws alone). It builds one :class:`~sb3_pcdqn.dqn.engine.Engine` of the S models, attaches each model
to its row (:meth:`PCDQN.attach`) and drives the engine's protocol once per step for all of them:

- :meth:`~sb3_pcdqn.dqn.engine.Engine.act` for every seed's slots (one stacked greedy pass);
- one env step for all worlds;
- each seed's bookkeeping (:meth:`PCDQN.after_pack_step`: its budget, statistics, schedules, target
  update), then :meth:`~sb3_pcdqn.dqn.engine.Engine.store` for the seeds still training;
- every ``train_freq`` steps past ``learning_starts``, :meth:`PCDQN.begin_training` of each seed,
  one :meth:`~sb3_pcdqn.dqn.engine.Engine.train_round` (one stacked gradient step per round step) and
  :meth:`PCDQN.end_training` of each seed.

These are the calls ``PCDQN.learn`` makes for one seed on an engine of its own, in the same order,
and every operation of the engine acts on each row alone, so a seed's trials, weights and Adam state
are bit for bit those it has when trained alone on CPU (``tests/test_packed.py``).

A seed stops when its trial budget is reached, as ``learn(total_trials=...)`` stops: its row is then
copied into its own model (:meth:`PCDQN.detach`), so its ``save`` writes that seed alone, and its
worlds keep being stepped (their results are dropped) until the last seed stops. A seed whose loss
diverges stops with its :class:`~sb3_pcdqn.errors.DivergenceError`; the others go on.

Callbacks other than the built-in trial recording are not run; ``train_freq`` must count steps.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace

import numpy as np
from stable_baselines3.common.type_aliases import TrainFrequencyUnit

from sb3_pcdqn.dqn.engine import Engine, with_terminal_observations
from sb3_pcdqn.dqn.pcdqn import PCDQN
from sb3_pcdqn.envs.records import TrialRecord, finished_trials
from sb3_pcdqn.envs.vec_env import MinefieldVecEnv
from sb3_pcdqn.errors import DivergenceError


@dataclass
class SeedRun:
    """What one seed of a pack did: its trials (numbered as if alone), and the error that stopped it, if any."""

    model: PCDQN
    records: list[TrialRecord] = field(default_factory=list)
    error: DivergenceError | None = None
    done: bool = False


class PackedPCDQN:
    """Trains ``models`` (one per seed, same configuration) together on ``env`` (their seed groups).

    :param models: the seeds' models, built as for single runs.
    :param env: the packed env: ``len(models)`` seed groups, in the models' order.
    """

    def __init__(self, models: Sequence[PCDQN], env: MinefieldVecEnv) -> None:
        if not models:
            raise ValueError("a pack needs at least one model")
        n = models[0].n_envs
        if env.num_envs != n * len(models):
            raise ValueError(f"env has {env.num_envs} slots; {len(models)} models of {n} slots need "
                             f"{n * len(models)}")
        for model in models:
            if model.n_envs != n or model.train_freq.unit != TrainFrequencyUnit.STEP:  # type: ignore[union-attr]
                raise ValueError("packed models need the same number of slots and a train_freq in steps")
        self.models, self.env, self.slots = list(models), env, n
        self.seeds = [SeedRun(model) for model in self.models]

    def learn(self, total_trials: int, on_finish: Callable[[int, SeedRun], None] | None = None,
              tb_log_names: Sequence[str] | None = None, on_step: Callable[[], bool] | None = None) -> list[SeedRun]:
        """Train every seed for ``total_trials`` trials (as ``PCDQN.learn(total_trials=...)`` each).

        :param on_finish: called with (seed position, its :class:`SeedRun`) the moment a seed stops,
            so that its results can be written while the others train on.
        :param tb_log_names: each seed's ``tb_log_name`` (its tensorboard folder, with a ``tensorboard_log``).
        :param on_step: called after every step (the seeds' ``records`` hold the trials so far); False stops
            every seed there.
        """
        S, models = len(self.models), self.models
        names = list(tb_log_names) if tb_log_names is not None else ["PCDQN"] * S
        obs = np.asarray(self.env.reset())
        for s, model in enumerate(models):
            model.begin_pack(total_trials, names[s])
        engine = Engine.of(models)
        for s, model in enumerate(models):
            model.attach(engine, s)
        lead, collected = models[0], 0
        try:
            while not all(seed.done for seed in self.seeds):
                active = [s for s, seed in enumerate(self.seeds) if not seed.done]
                warmup = [m.num_timesteps < m.learning_starts for m in models]
                actions = engine.act(obs, active, [m.exploration_rate for m in models], warmup).reshape(-1)
                stepped, rewards, dones, infos = self.env.step(actions)
                new_obs = np.asarray(stepped)
                storing = [s for s in active if self._after_step(s, new_obs, dones, infos, on_finish)]
                engine.store(storing, obs, with_terminal_observations(new_obs, dones, infos), actions, rewards,
                             dones, infos)
                collected, obs = collected + 1, new_obs
                if on_step is not None and not on_step():
                    break
                active = [s for s, seed in enumerate(self.seeds) if not seed.done]
                if active and collected % lead.train_freq.frequency == 0:  # type: ignore[union-attr]
                    self._train(engine, active, on_finish)
        finally:
            for s, seed in enumerate(self.seeds):
                if not seed.done:
                    models[s].detach()
        return self.seeds

    def _after_step(self, s: int, new_obs: np.ndarray, dones: np.ndarray, infos: list[dict],
                    on_finish: Callable[[int, SeedRun], None] | None) -> bool:
        """Seed s's share of a step: its trial records (numbered as its own env numbers them) and its
        bookkeeping; returns whether it stores the step's transitions (not on the step it stops)."""
        n, seed = self.slots, self.seeds[s]
        part = slice(s * n, (s + 1) * n)
        base = s * (self.env.n_worlds // len(self.models))
        for record in finished_trials(infos[part]):
            seed.records.append(replace(record, index=len(seed.records), world=record.world - base))
        if seed.model.after_pack_step(new_obs[part], dones[part], infos[part]):
            return True
        self._finish(s, on_finish)
        return False

    def _finish(self, s: int, on_finish: Callable[[int, SeedRun], None] | None) -> None:
        seed = self.seeds[s]
        seed.done = True
        seed.model.detach()
        if on_finish is not None:
            on_finish(s, seed)

    def _train(self, engine: Engine, active: list[int], on_finish: Callable[[int, SeedRun], None] | None) -> None:
        """``PCDQN.train`` of every active seed past its warm-up, with one stacked gradient step per round step."""
        lead = self.models[active[0]]
        if not (lead.num_timesteps > 0 and lead.num_timesteps > lead.learning_starts):
            return
        steps = lead.gradient_steps if lead.gradient_steps >= 0 else lead.train_freq.frequency * self.slots  # type: ignore[union-attr]
        if steps <= 0:
            return
        lr, betas = np.zeros(len(self.models)), np.zeros(len(self.models))
        for s in active:
            lr[s], betas[s] = self.models[s].begin_training()
        result = engine.train_round(active, steps, lead.batch_size, lr, betas)
        for s in active:
            try:
                self.models[s].end_training(steps, result.losses[s])
            except DivergenceError as err:
                self.seeds[s].error = err
                self._finish(s, on_finish)
