"""S seeds of one PCDQN configuration trained together in one process, each exactly as if alone.

:class:`PackedPCDQN` takes S :class:`~sb3_pcdqn.dqn.pcdqn.PCDQN` models (one per seed, each with its
own replay buffer, exploration and sampling generators, networks and Adam state) and one
:class:`~sb3_pcdqn.envs.vec_env.MinefieldVecEnv` whose worlds are the S seeds' worlds side by side
(a *seed group* each: ``seed=[seed_0, ..., seed_{S-1}]``, so every group draws the trials its seed
draws alone). What costs a fixed amount per call is paid once for all S:

- one env step for all worlds;
- one forward pass of the S online networks, stacked, for the greedy actions;
- one :func:`~sb3_pcdqn.dqn.functional.gradient_step` on the S minibatches, stacked
  (:class:`~sb3_pcdqn.dqn.flat.FlatPolicies` binds the S networks to rows of one buffer).

Everything per seed runs through the seed's own model, in the order ``PCDQN.learn`` runs it (SB3's
``collect_rollouts`` and ``train``): its warm-up actions, its epsilon draws, storing its transitions,
its schedules, its target updates, its sampling, its loss checks and priority updates. Every operation
on the stacks acts on each seed's slice alone, so a seed's trials are bit for bit those it has when
trained alone with ``PCDQN.learn`` on CPU (``tests/test_packed.py``).

A seed stops when its trial budget is reached, as ``learn(total_trials=...)`` stops; its worlds and
rows keep being stepped (their results are dropped) until the last seed stops. A seed whose loss
diverges stops with its :class:`~sb3_pcdqn.errors.DivergenceError`; the others go on.

Callbacks other than the built-in trial recording are not run; ``train_freq`` must count steps.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace

import numpy as np
import torch as th
from stable_baselines3.common.type_aliases import TrainFrequencyUnit

from sb3_pcdqn.dqn.flat import FlatPolicies
from sb3_pcdqn.dqn.functional import Batch
from sb3_pcdqn.dqn.packed_replay import PackedReplay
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

    :param models: the seeds' models, built as for single runs (each on a VecEnv of one seed's worlds,
        which gives it its spaces and is never stepped).
    :param env: the packed env: ``len(models)`` seed groups, in the models' order.
    """

    def __init__(self, models: Sequence[PCDQN], env: MinefieldVecEnv) -> None:
        if not models:
            raise ValueError("a pack needs at least one model")
        first = models[0]
        n = first.n_envs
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
        S, n = len(self.models), self.slots
        names = list(tb_log_names) if tb_log_names is not None else ["PCDQN"] * S
        obs = np.asarray(self.env.reset())
        for s, model in enumerate(self.models):
            model._begin_trial_budget(total_trials, names[s])
            model._last_obs = obs[s * n:(s + 1) * n]
        binding = FlatPolicies.bind([model.policy for model in self.models])
        if binding is None:
            raise ValueError("packed models need PCDQN's default network kind (ReLU trunk, no stream layers) "
                             "and Adam")
        for model in self.models:
            model._flat = None  # the pack steps them; a later learn() binds each on its own again
        self._binding = binding
        self._replay = PackedReplay([model.replay_buffer for model in self.models])
        collected = 0
        while not all(seed.done for seed in self.seeds):
            actions = self._actions(obs)
            stepped, rewards, dones, infos = self.env.step(actions)
            new_obs = np.asarray(stepped)
            next_obs = new_obs.copy()
            for i in np.flatnonzero(dones).tolist():
                terminal = infos[i].get("terminal_observation")
                if terminal is not None:
                    next_obs[i] = terminal
            storing = [s for s, seed in enumerate(self.seeds)
                       if not seed.done and self._after_step(s, seed, actions, new_obs, dones, infos, on_finish)]
            self._replay.store(storing, obs, next_obs, actions, rewards, dones, infos)  # as _store_transition
            collected += 1
            obs = new_obs
            if on_step is not None and not on_step():
                break
            active = [s for s, seed in enumerate(self.seeds) if not seed.done]
            if not active:
                break
            lead = self.models[active[0]]
            if collected % lead.train_freq.frequency == 0:  # type: ignore[union-attr]
                if lead.num_timesteps > 0 and lead.num_timesteps > lead.learning_starts:
                    steps = lead.gradient_steps if lead.gradient_steps >= 0 else lead.train_freq.frequency * n  # type: ignore[union-attr]
                    if steps > 0:
                        self._train(active, steps, lead.batch_size, on_finish)
        binding.sync_optimizer()
        return self.seeds

    # ------------------------------------------------------------------ collecting
    def _actions(self, obs: np.ndarray) -> np.ndarray:
        """Every seed's actions, as ``_sample_action`` draws them alone; greedy rows from one stacked pass."""
        n = self.slots
        actions = np.zeros(len(self.models) * n, dtype=np.int64)
        greedy: np.ndarray | None = None
        for s, model in enumerate(self.models):
            if self.seeds[s].done:
                continue
            part = slice(s * n, (s + 1) * n)
            if model.num_timesteps < model.learning_starts:
                actions[part] = [model.action_space.sample() for _ in range(n)]
                continue
            explore, randoms = model._explore_draws(n)
            if randoms is not None and len(randoms) == n:
                actions[part] = randoms
                continue
            if greedy is None:
                greedy = self._binding.greedy(obs)
            actions[part] = greedy[s]
            if randoms is not None:
                actions[part][explore] = randoms
        return actions

    def _after_step(self, s: int, seed: SeedRun, actions: np.ndarray, new_obs: np.ndarray, dones: np.ndarray,
                    infos: list[dict], on_finish: Callable[[int, SeedRun], None] | None) -> bool:
        """One seed's share of a step, in ``collect_rollouts``' order (its stop check comes first); returns
        whether the seed stores the step's transitions (not on the step it stops)."""
        n, model = self.slots, seed.model
        part = slice(s * n, (s + 1) * n)
        seed_infos = infos[part]
        model.num_timesteps += n
        base = s * (self.env.n_worlds // len(self.models))
        for record in finished_trials(seed_infos):  # numbered as the seed's own env numbers them
            seed.records.append(replace(record, index=len(seed.records), world=record.world - base))
        if model.trials_done >= model._total_trials:  # type: ignore[operator]  # the budget was reached
            self._finish(s, seed, on_finish)
            return False
        model._update_info_buffer(seed_infos, dones[part])
        model._last_original_obs, model._last_obs = model._last_obs, new_obs[part]
        model._update_current_progress_remaining(model.num_timesteps, model._total_timesteps)
        model._on_step()
        for done in dones[part]:
            if done:
                model._episode_num += 1
                if model._episode_num % 4 == 0:  # learn()'s default log_interval
                    model.dump_logs()
        return True

    def _finish(self, s: int, seed: SeedRun, on_finish: Callable[[int, SeedRun], None] | None) -> None:
        seed.done = True
        self._binding.sync_optimizer(s)
        if on_finish is not None:
            on_finish(s, seed)

    # ------------------------------------------------------------------ training
    def _train(self, active: list[int], gradient_steps: int, batch_size: int,
               on_finish: Callable[[int, SeedRun], None] | None) -> None:
        """``PCDQN.train`` of every active seed, with one stacked gradient step per round."""
        models = self.models
        lr = np.zeros(len(models))
        for s in active:
            lr[s] = models[s]._start_training()
        losses: dict[int, list[float]] = {s: [] for s in active}
        lead = models[active[0]]
        for _ in range(gradient_steps):
            betas = np.array([models[s].beta for s in active])
            sampled, indices = self._replay.sample(active, batch_size, betas)
            if len(active) == len(models):
                batch = sampled
            else:  # rows of stopped seeds get a copy of an active seed's batch (their results are dropped)
                where = np.zeros(len(models), dtype=np.int64)
                where[active] = np.arange(len(active))
                batch = Batch(*(part[th.from_numpy(where)] for part in sampled))
            step = self._binding.step(batch, lr, lead.double_q, lead.max_grad_norm, np.array(active))
            values = step.loss.tolist()
            sampled_rows = list(active)
            kept = []  # positions in sampled_rows of the seeds whose loss passed
            for i, s in enumerate(sampled_rows):
                try:
                    models[s]._check_loss(values[s], losses[s])
                    kept.append(i)
                except DivergenceError as err:
                    self.seeds[s].error = err
                    active.remove(s)
                    self._finish(s, self.seeds[s], on_finish)
            if kept:
                seeds_kept = [sampled_rows[i] for i in kept]
                td = step.td_error.cpu().numpy()
                self._replay.update_priorities(seeds_kept, indices[kept], td[seeds_kept])
        for s in active:
            models[s]._finish_training(gradient_steps, losses[s])
