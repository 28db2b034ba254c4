"""What the medium does in trained models' greedy trials: ``python reports/stigmergy/rollouts.py GRID VARIANT [...]``.

For each variant of the grid output folder GRID, every seed's ``model.zip`` (read without unpickling)
plays 400 greedy trials on its own env config, seed 1000, one world; a row is the mean over the seeds.
Besides the four outcome rates it splits the agents of each trial by when they were on the field:

- *before the first arrival*: every agent, up to the step on which the trial's first agent arrived (the
  step a mark can first be laid); *after it*: the agents still on the field then, the followers;
- ``follower success``: the share of the followers that arrive; ``finder trials``: the share of trials
  in which some agent arrives at all;
- ``steps to target after``: the followers' mean number of steps from the first arrival to their own;
- ``approach/step``: the mean decrease of the Euclidean distance to the own target per agent-step, before
  and after the first arrival (1.41 at most: a diagonal step straight at it);
- ``attractor held after``: the share of the followers' steps on which the agent holds an attractor;
- ``blind neighbours``: the share of agent-steps with another agent on the field within 2 cells
  (Chebyshev) but on none of the 8 sonar rays (a knight's move away), the configuration the sonar
  cannot see;
- ``collisions unseen``: of the agents that collided, the share whose every partner (the agents that
  collided on the same cell) was, before the move, on none of its 8 sonar rays: the collisions the
  sonar could not have warned of (compass8 tasks only; the moved-to cell is the action's).
"""

from __future__ import annotations

import sys

import numpy as np

from sb3_pcdqn.envs.core import DX, DY
from sb3_pcdqn.envs.vec_env import make_minefield_vec_env
from sb3_pcdqn.experiments.evaluation.evaluate import load_policy, read_run_config

TRIALS = 400
SEED = 1000


def rollouts(path: str) -> dict[str, float]:
    config = read_run_config(path)
    env = make_minefield_vec_env(n_worlds=1, seed=SEED, **config["env"])
    policy = load_policy(path, env)
    core, n, size = env.sim.core, env.n_agents, env.sim.config.size
    obs = env.reset()
    counts = {"arrived": 0, "hit_mine": 0, "collision": 0, "timeout": 0}
    trials = finder_trials = followers = followers_arrived = 0
    follow_steps: list[int] = []
    approach = {"before": [0.0, 0], "after": [0.0, 0]}
    held_after = [0, 0]
    blind = [0, 0]
    unseen = [0, 0]
    first_arrival: int | None = None
    following = np.zeros(n, dtype=bool)
    while trials < TRIALS:
        active = core.active[0].copy()
        x0, y0 = core.x[0].copy(), core.y[0].copy()
        d0 = np.hypot(x0 - core.own_target_x[0], y0 - core.own_target_y[0])
        dx, dy = x0[:, None] - x0[None, :], y0[:, None] - y0[None, :]
        near = (np.maximum(np.abs(dx), np.abs(dy)) <= 2) & ~np.eye(n, dtype=bool) & active[None, :]
        on_ray = (dx == 0) | (dy == 0) | (np.abs(dx) == np.abs(dy))
        blind[0] += int((near & ~on_ray).any(axis=1)[active].sum())
        blind[1] += int(active.sum())
        if first_arrival is not None:
            held_after[0] += int((env.sim.att_has[0] & following & active).sum())
            held_after[1] += int((following & active).sum())
        actions, _ = policy.predict(obs, deterministic=True)
        x1 = np.clip(x0 + DX[actions], 0, size - 1)  # a move off the field is not made (compass8)
        y1 = np.clip(y0 + DY[actions], 0, size - 1)
        obs, _, _, infos = env.step(actions)
        outcome = [infos[k].get("outcome") for k in range(n)]  # None: still on the field (or padding)
        crashed = np.flatnonzero([o == "collision" for o in outcome])
        for k in crashed.tolist():
            partners = [j for j in crashed.tolist() if j != k and (x1[j], y1[j]) == (x1[k], y1[k])]
            unseen[0] += all(not on_ray[k, j] for j in partners)
            unseen[1] += 1
        record = infos[0].get("trial")  # the trial ended: the world already holds the next one
        t = int(record.steps) if record is not None else int(core.t[0])
        arrived = np.array([o == "arrived" for o in outcome])
        stays = active & np.array([o is None for o in outcome])
        phase = "before" if first_arrival is None else "after"
        if record is None:  # positions after the step are the world's; arrivals are at distance 0
            d1 = np.hypot(core.x[0] - core.own_target_x[0], core.y[0] - core.own_target_y[0])
            moved = stays | arrived
            approach[phase][0] += float((d0 - np.where(arrived, 0.0, d1))[moved].sum())
            approach[phase][1] += int(moved.sum())
        else:
            approach[phase][0] += float(d0[arrived].sum())
            approach[phase][1] += int(arrived.sum())
        if first_arrival is None and arrived.any():
            first_arrival = t
            following = stays.copy()  # on the field after the first arrival's step
        elif first_arrival is not None:
            follow_steps.extend([t - first_arrival] * int((following & arrived).sum()))
        if record is not None:
            trials += 1
            for key in counts:
                counts[key] += getattr(record, key)
            if first_arrival is not None:
                finder_trials += 1
                followers += int(following.sum())
                followers_arrived += sum(record.outcomes[k] == "arrived" for k in np.flatnonzero(following))
            first_arrival, following = None, np.zeros(n, dtype=bool)
    agents = TRIALS * n
    return {
        **{key: value / agents for key, value in counts.items()},
        "finder_trials": finder_trials / TRIALS,
        "follower_success": followers_arrived / followers if followers else float("nan"),
        "followers_per_trial": followers / TRIALS,
        "steps_to_target_after": float(np.mean(follow_steps)) if follow_steps else float("nan"),
        "approach_before": approach["before"][0] / max(approach["before"][1], 1),
        "approach_after": approach["after"][0] / max(approach["after"][1], 1),
        "attractor_held_after": held_after[0] / held_after[1] if held_after[1] else float("nan"),
        "blind_neighbours": blind[0] / blind[1],
        "collisions_unseen": unseen[0] / unseen[1] if unseen[1] else float("nan"),
    }


def main(argv: list[str]) -> None:
    from pathlib import Path

    grid, variants = Path(argv[0]), argv[1:]
    columns = ("arrived", "hit_mine", "collision", "timeout", "finder_trials", "follower_success",
               "followers_per_trial", "steps_to_target_after", "approach_before", "approach_after",
               "attractor_held_after", "blind_neighbours", "collisions_unseen")
    print("| variant | seeds | " + " | ".join(c.replace("_", " ") for c in columns) + " |")
    print("|---" * (len(columns) + 2) + "|")
    for variant in variants:
        zips = sorted((grid / "runs").glob(f"{variant}__seed=*/model.zip"))
        rows = [rollouts(str(path)) for path in zips]
        row = {c: float(np.nanmean([r[c] for r in rows])) for c in columns}
        cells = [f"{row[c]:.3f}" if c in ("approach_before", "approach_after", "steps_to_target_after",
                                          "followers_per_trial") else f"{100 * row[c]:.1f}%" for c in columns]
        print(f"| {variant} | {len(rows)} | " + " | ".join(cells) + " |", flush=True)


if __name__ == "__main__":
    main(sys.argv[1:])
