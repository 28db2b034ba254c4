"""The ``train`` benchmark's packed-seeds case and its breakdown of one training step (see benchmarks/train.py).

Packed seeds: ``PackedPCDQN`` training seeds 0..S-1 of the headline task for a trial budget, against
one ``PCDQN.learn`` of seed 0 with the same budget, alternating in one process; each figure is total
timesteps over the wall time of the training call (the pack's seeds finish at different steps, and
its worlds keep stepping until the last one does, so the figure counts what the pack really costs).

Breakdown: a PCDQN trained past ``learning_starts`` on the headline task, then each part of one
VecEnv step timed alone (microseconds per call, median of repeats), and ``learn()`` timed as a whole
per VecEnv step; "other" is the whole minus the parts (SB3's collection loop, storing the transition,
schedules, logging and Python glue).
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable
from typing import Any

PACK_SEEDS = 10
DEFAULT_PACK_TRIALS = 150
PARTS = ("sample", "forward", "loss", "backward", "optimizer", "priorities", "predict", "env")


def packed_case(task: dict[str, Any], algo: dict[str, Any], trials: int, repeats: int) -> dict[str, Any]:
    """Timesteps/s of S packed seeds (all of them) against one seed alone; the table row."""
    import sb3_pcdqn
    from benchmarks._common import alternate
    from sb3_pcdqn.dqn.packed import PackedPCDQN
    from sb3_pcdqn.experiments.learners import LEARNERS

    def build(seed: int) -> Any:
        env = sb3_pcdqn.make_minefield_vec_env(n_worlds=1, seed=seed, **task)
        return LEARNERS["pcdqn"].build(algo, env, seed, device="cpu")

    timesteps: dict[str, int] = {}

    def single(budget: int = trials) -> float:
        model = build(0)
        start = time.perf_counter()
        model.learn(total_trials=budget)
        timesteps["single"] = int(model.num_timesteps)
        return model.num_timesteps / (time.perf_counter() - start)

    def packed(budget: int = trials) -> float:
        seeds = list(range(PACK_SEEDS))
        pack = PackedPCDQN(
            [build(s) for s in seeds], sb3_pcdqn.make_minefield_vec_env(n_worlds=len(seeds), seed=seeds, **task)
        )
        start = time.perf_counter()
        runs = pack.learn(budget)
        total = sum(run.model.num_timesteps for run in runs)
        timesteps["packed"] = int(total)
        return total / (time.perf_counter() - start)

    single(10)  # untimed: first-call costs
    packed(10)
    rates = alternate({"single": single, "packed": packed}, repeats)
    return {
        "seeds": PACK_SEEDS,
        "trials": trials,
        "single_timesteps": timesteps["single"],
        "packed_timesteps": timesteps["packed"],
        "single_steps_per_s": rates["single"],
        "packed_steps_per_s": rates["packed"],
        "packed_vs_single": rates["packed"] / rates["single"],
    }


def step_breakdown(task: dict[str, Any], algo: dict[str, Any], warm_timesteps: int, repeats: int) -> dict[str, Any]:
    """Microseconds of each part of one VecEnv step (one gradient step with train_freq 1) and of the whole."""
    import numpy as np
    import torch as th

    import sb3_pcdqn
    from sb3_pcdqn.dqn.functional import Batch, backward, clip_grad_norm, loss_gradient, q_values, td_loss
    from sb3_pcdqn.experiments.learners import LEARNERS

    env = sb3_pcdqn.make_minefield_vec_env(n_worlds=1, seed=0, **task)
    model: Any = LEARNERS["pcdqn"].build(algo, env, 0, device="cpu")
    model.learn(total_timesteps=warm_timesteps)
    flat = model._flat_policy()
    layout, online, target, grads, adam = flat.layout, flat.online, flat.target, flat.grads, flat.adam
    batch_size, obs = model.batch_size, env.reset()
    batch, indices = model._sample(batch_size)
    stacked = Batch(*(t.unsqueeze(0) for t in batch))
    state: dict[str, Any] = {}

    def forward() -> None:
        with th.no_grad():
            inputs: list[th.Tensor] = []
            state["next_target"] = q_values(layout, target.columns, stacked.next_observations, flat.mixer)
            both = q_values(
                layout, online.columns, th.cat([stacked.observations, stacked.next_observations], 1), flat.mixer, inputs
            )
            state["q"], state["next_online"] = both[:, :batch_size], both[:, batch_size:]
            state["inputs"] = [h[:, :, :batch_size] for h in inputs]

    def loss() -> None:
        with th.no_grad():
            current = state["q"].gather(-1, stacked.actions)
            _, td, _ = td_loss(current, state["next_target"], state["next_online"], stacked)
            state["td"] = td
            state["grad_out"] = loss_gradient(td, stacked.weights) * flat.picker[stacked.actions.squeeze(-1)]

    def backward_pass() -> None:
        with th.no_grad():
            backward(online.columns, state["inputs"], state["grad_out"], grads.columns)

    def optimizer() -> None:
        with th.no_grad():
            clip_grad_norm(grads.flat, model.max_grad_norm)
            adam.step(np.array([0.0]))  # lr 0: the moments move, the network does not

    forward()
    loss()
    td_numpy = state["td"][0].reshape(-1).numpy().copy()
    actions = np.zeros(env.num_envs, dtype=np.int64)
    parts: dict[str, Callable[[], Any]] = {
        "sample": lambda: model._sample(batch_size),
        "forward": forward,
        "loss": loss,
        "backward": backward_pass,
        "optimizer": optimizer,
        "priorities": lambda: model.replay_buffer.update_priorities(indices, td_numpy),
        "predict": lambda: model.predict(obs),
        "env": lambda: env.step(actions),
    }
    row: dict[str, Any] = {name: _microseconds(fn, repeats) for name, fn in parts.items()}
    steps = max(warm_timesteps // env.num_envs // 4, 200)
    whole = []
    for _ in range(repeats):
        start = time.perf_counter()
        model.learn(total_timesteps=steps * env.num_envs, reset_num_timesteps=False)
        whole.append((time.perf_counter() - start) / steps * 1e6)
    row["step"] = statistics.median(whole)
    row["other"] = row["step"] - sum(row[name] for name in PARTS)
    return row


def _microseconds(fn: Callable[[], Any], repeats: int, calls: int = 400) -> float:
    """Median over ``repeats`` of the mean time of ``calls`` calls of ``fn``, in microseconds."""
    for _ in range(calls // 4):
        fn()
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        for _ in range(calls):
            fn()
        times.append((time.perf_counter() - start) / calls * 1e6)
    return statistics.median(times)
