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
    from sb3_pcdqn.experiments.schema.learners import LEARNERS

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
    """Microseconds of each part of one VecEnv step (one gradient step with train_freq 1) and of the whole.

    The parts are the engine's (``model.engine``, sb3_pcdqn/dqn/engine.py), called as ``train_round``
    calls them: sample, forward (the online pass over s and s', the target pass over s', the target
    values), loss (the head's loss and its gradient by autograd), backward (the network's), optimizer
    (clipping and Adam, at learning rate 0 so the network stays as trained), priorities.
    """
    import numpy as np
    import torch as th

    import sb3_pcdqn
    from sb3_pcdqn.experiments.schema.learners import LEARNERS

    env = sb3_pcdqn.make_minefield_vec_env(n_worlds=1, seed=0, **task)
    model: Any = LEARNERS["pcdqn"].build(algo, env, 0, device="cpu")
    model.learn(total_timesteps=warm_timesteps)
    engine = model.engine
    stack, network, head = engine.stack, engine.network, engine.head
    batch_size, obs = model.batch_size, env.reset()
    betas = np.array([0.4])
    batch, indices = engine.replay.sample([0], batch_size, betas)
    state: dict[str, Any] = {}

    def forward() -> None:
        out, next_online, tape = network.forward_train(stack.online, batch.observations, batch.next_observations)
        state["target"] = head.target(network.forward(stack.target, batch.next_observations), next_online, batch)
        state["out"], state["tape"] = out, tape

    def loss() -> None:
        with th.enable_grad():
            output = state["out"].detach().requires_grad_(True)
            value, errors = head.loss(head.chosen(output, batch.actions), state["target"], batch.weights)
            (state["grad_out"],) = th.autograd.grad(value.sum(), output)
        state["errors"] = errors

    def backward_pass() -> None:
        network.backward(state["tape"], state["grad_out"], stack.grads)

    def optimizer() -> None:
        stack.clip_gradients(model.max_grad_norm)
        stack.optimizer.step(np.array([0.0]), [0])  # lr 0: the moments move, the network does not

    forward()
    loss()
    errors = state["errors"].numpy().copy()
    actions = np.zeros(env.num_envs, dtype=np.int64)
    parts: dict[str, Callable[[], Any]] = {
        "sample": lambda: engine.replay.sample([0], batch_size, betas),
        "forward": forward,
        "loss": loss,
        "backward": backward_pass,
        "optimizer": optimizer,
        "priorities": lambda: engine.replay.update_priorities([0], indices, errors),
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


def step_multiply_adds(sizes: tuple[int, ...], batch_size: int, double_q: bool = True) -> int:
    """Multiply-adds of one gradient step of one model of layer widths ``sizes`` (input .. head output)
    on ``batch_size`` rows: the online pass (over s and s' with double_q), the target pass over s', and
    the backward (one product per layer for the weight gradients, one per hidden layer for the inputs')."""
    layer = [a * b for a, b in zip(sizes[:-1], sizes[1:])]
    forward = sum(layer) * batch_size
    return forward * (2 if double_q else 1) + forward + forward + (sum(layer) - layer[0]) * batch_size


def packed_step_floor(task: dict[str, Any], algo: dict[str, Any], seeds: int, repeats: int) -> dict[str, Any]:
    """One gradient step of ``seeds`` packed models per seed, in microseconds, beside its floor: the step's
    multiply-adds at the rate this machine's torch reaches on one large matrix product. Also the same step
    with the autograd reference network instead of the closed-form kernel, and both for one model alone
    (what the kernel saves: where it pays)."""
    import numpy as np
    import torch as th

    import sb3_pcdqn
    from sb3_pcdqn.dqn.engine import Engine
    from sb3_pcdqn.experiments.schema.learners import LEARNERS

    models = []
    for seed in range(seeds):
        env = sb3_pcdqn.make_minefield_vec_env(n_worlds=1, seed=seed, **task)
        model: Any = LEARNERS["pcdqn"].build({**algo, "learning_starts": 0}, env, seed, device="cpu")
        model.learn(total_timesteps=4 * model.batch_size)
        models.append(model)
    engine, reference = Engine.of(models), Engine.of(models, kernel=False)
    rows, lr, betas = list(range(seeds)), np.zeros(seeds), np.full(seeds, 0.4)
    batch = models[0].batch_size
    per_seed = _microseconds(lambda: engine.train_round(rows, 1, batch, lr, betas), repeats, calls=100) / seeds
    reference_per_seed = _microseconds(lambda: reference.train_round(rows, 1, batch, lr, betas), repeats,
                                       calls=100) / seeds
    one, one_reference = Engine.of(models[:1]), Engine.of(models[:1], kernel=False)
    single = _microseconds(lambda: one.train_round([0], 1, batch, lr[:1], betas[:1]), repeats, calls=100)
    single_reference = _microseconds(lambda: one_reference.train_round([0], 1, batch, lr[:1], betas[:1]), repeats,
                                     calls=100)
    a, b = th.randn(512, 512), th.randn(512, 512)
    matmul_us = _microseconds(lambda: th.mm(a, b), repeats, calls=50)
    rate = 512**3 / (matmul_us * 1e-6)  # multiply-adds per second
    sizes = engine.network.layout.sizes if hasattr(engine.network, "layout") else None
    macs = step_multiply_adds(tuple(sizes), batch) if sizes else 0
    floor = macs / rate * 1e6
    return {"seeds": seeds, "batch": batch, "step_per_seed_us": per_seed, "multiply_adds": macs,
            "gmacs_per_s": rate / 1e9, "floor_us": floor, "step_vs_floor": per_seed / floor if floor else float("nan"),
            "reference_step_per_seed_us": reference_per_seed, "one_model_step_us": single,
            "one_model_reference_step_us": single_reference}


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
