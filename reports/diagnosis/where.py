"""Where does a trained model lose? ``python reports/diagnosis/where.py RUNS_FOLDER VARIANT [...]``.

For each variant of a grid output folder, every seed's ``model.zip`` (read without unpickling) plays 1000
trials of its own env on layout seed 9000 (16 worlds), once greedy and once with 2% random actions (the
training runs' final epsilon, at which the grids' "final success" is measured). A row is the mean over
the seeds. Columns (shares of agents unless named otherwise):

- ``greedy`` / ``eps 0.02``: success, and the collisions and mine hits of the greedy trials;
- ``collision partner on a ray``: of the collided agents, those whose partner (an agent that ended on the
  same cell) was on one of its 8 sonar rays before the move, at a distance of 1 or 2 cells: a neighbour it
  could see;
- ``scripted differs``: of the failed agents (mine or collision), those whose fatal step's observation
  gets another action from the scripted policy, one that would not have been fatal (the cell it moves to
  is no mine and, for a collision, not the partner's cell);
- ``success by start distance``: success of the agents whose own target starts within 5, 5-10 and beyond
  10 cells (Euclidean);
- ``agree``: share of all greedy agent-steps where the model picks the scripted policy's action;
- ``Q``, ``G``: the mean greedy Q-value of the agents' first state and the mean discounted return
  (the run's gamma) they then earned; ``Q - G`` on every greedy step, by the step's outcome: the last step
  of an agent that arrived, that hit a mine, that collided, and all other steps.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import torch as th

from sb3_pcdqn.baselines.scripted_policy import ObservationLayout, scripted_actions
from sb3_pcdqn.envs.core import DX, DY
from sb3_pcdqn.envs.records import finished_trials
from sb3_pcdqn.envs.vec_env import make_minefield_vec_env
from sb3_pcdqn.experiments.evaluation.evaluate import load_policy, read_run_config

TRIALS, SEED, N_WORLDS, EPS = 1000, 9000, 16, 0.02


def play(path: Path, eps: float, detail: bool) -> dict[str, float]:
    config = read_run_config(path)
    gamma = float((config.get("algo") or {}).get("gamma", 0.99))
    env = make_minefield_vec_env(n_worlds=N_WORLDS, seed=SEED, **config["env"])
    policy = load_policy(path, env)
    layout = ObservationLayout.of(env.config)
    core, K, N, size = env.sim.core, env.n_worlds, env.n_agents, env.config.size
    rng = np.random.default_rng(SEED)
    obs = env.reset()
    episode = np.arange(K * N)  # each slot's current agent episode (a fresh id when the slot's episode ends)
    next_id = K * N
    rows: list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = []  # (episode, t, Q(s, a), reward)
    t_slot = np.zeros(K * N, dtype=np.int64)
    start_dist: dict[int, float] = {}
    outcome_of: dict[int, str] = {}
    stats = {"partner_seen": 0, "collided": 0, "failed": 0, "scripted_safe": 0, "agree": 0, "steps": 0}
    done: list = []
    while len(done) < TRIALS:
        live = ~env.padding_mask
        x0, y0 = core.x.reshape(-1).copy(), core.y.reshape(-1).copy()
        for k in np.flatnonzero(live & (t_slot == 0)).tolist():
            w, i = divmod(k, N)
            dx, dy = x0[k] - core.own_target_x[w, i], y0[k] - core.own_target_y[w, i]
            start_dist[int(episode[k])] = float(np.hypot(dx, dy))
        with th.no_grad():
            q = policy.q_net(th.as_tensor(obs)).numpy()
        greedy = q.argmax(1)
        explore = rng.random(len(greedy)) < eps
        actions = np.where(explore, rng.integers(0, q.shape[1], len(greedy)), greedy)
        script = scripted_actions(obs, layout)
        stats["agree"] += int((script == greedy)[live].sum())
        stats["steps"] += int(live.sum())
        x1, y1 = np.clip(x0 + DX[actions], 0, size - 1), np.clip(y0 + DY[actions], 0, size - 1)
        xs, ys = np.clip(x0 + DX[script], 0, size - 1), np.clip(y0 + DY[script], 0, size - 1)
        mines = [set(zip(core.mine_x[w].tolist(), core.mine_y[w].tolist())) for w in range(K)] if detail else None
        obs, reward, dones, infos = env.step(actions)
        idx = np.flatnonzero(live)
        rows.append((episode[idx].copy(), t_slot[idx].copy(), q[idx, actions[idx]], reward[idx].copy()))
        for k in idx.tolist():
            o = infos[k].get("outcome")
            if o is None:
                continue
            outcome_of[int(episode[k])] = o
            if o not in ("hit_mine", "collision") or not detail:
                continue
            w = k // N
            stats["failed"] += 1
            partners = [j for j in range(w * N, w * N + N) if j != k and infos[j].get("outcome") == "collision"
                        and (x1[j], y1[j]) == (x1[k], y1[k])]
            safe = script[k] != actions[k] and (xs[k], ys[k]) not in mines[w] and all(
                (xs[k], ys[k]) != (x1[j], y1[j]) for j in partners)
            stats["scripted_safe"] += int(safe)
            if o == "collision":
                stats["collided"] += 1
                dx, dy = [int(x0[j] - x0[k]) for j in partners], [int(y0[j] - y0[k]) for j in partners]
                stats["partner_seen"] += int(any(a == 0 or b == 0 or abs(a) == abs(b) for a, b in zip(dx, dy)))
        t_slot[live] += 1
        ended = np.flatnonzero(dones)
        t_slot[ended] = 0
        episode[ended] = np.arange(next_id, next_id + ended.size)
        next_id += ended.size
        done += finished_trials(infos)
    agents = sum(t.n_agents for t in done[:TRIALS])
    result = {k: sum(getattr(t, k) for t in done[:TRIALS]) / agents for k in ("arrived", "collision", "hit_mine")}
    if not detail:
        return result
    ep, t, qsa, r = (np.concatenate(c) for c in zip(*rows))
    order = np.lexsort((t, ep))
    ep, t, qsa, r = ep[order], t[order], qsa[order], r[order]
    g = np.zeros_like(r)
    for i in range(len(r) - 1, -1, -1):  # discounted return of every step, within its episode
        g[i] = r[i] + (gamma * g[i + 1] if i + 1 < len(r) and ep[i + 1] == ep[i] else 0.0)
    last = np.r_[ep[1:] != ep[:-1], True]
    kind = np.array([outcome_of.get(int(e), "open") for e in ep])
    first = t == 0
    bins = {"<5": (0, 5), "5-10": (5, 10), ">10": (10, np.inf)}
    dist = {e: d for e, d in start_dist.items() if e in outcome_of}
    for name, (lo, hi) in bins.items():
        eps_in = [e for e, d in dist.items() if lo <= d < hi]
        result[f"success {name}"] = np.mean([outcome_of[e] == "arrived" for e in eps_in]) if eps_in else np.nan
    result.update({
        "partner_seen": stats["partner_seen"] / max(stats["collided"], 1),
        "scripted_safe": stats["scripted_safe"] / max(stats["failed"], 1),
        "agree": stats["agree"] / stats["steps"],
        "Q0": float(qsa[first].mean()), "G0": float(g[first].mean()),
        "bias_arrived": float((qsa - g)[last & (kind == "arrived")].mean()),
        "bias_mine": float((qsa - g)[last & (kind == "hit_mine")].mean()),
        "bias_collision": float((qsa - g)[last & (kind == "collision")].mean()),
        "bias_other": float((qsa - g)[~last].mean()),
    })
    return result


def main(argv: list[str]) -> None:
    folder, variants = Path(argv[0]), argv[1:]
    th.set_num_threads(1)
    print("| variant | seeds | greedy | collision | mine | eps 0.02 | partner on a ray | scripted differs | "
          "success <5 | 5-10 | >10 | agree | Q | G | Q - G arrived | Q - G mine | Q - G collision | Q - G other |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for variant in variants:
        zips = sorted(folder.glob(f"runs/{variant}__*/model.zip"))
        if not zips:
            raise SystemExit(f"{folder}/runs has no {variant}__* run with a model.zip")
        greedy = [play(z, 0.0, True) for z in zips]
        noisy = [play(z, EPS, False) for z in zips]

        def m(key: str, rows: list[dict[str, float]] = greedy) -> float:
            return float(np.nanmean([row[key] for row in rows]))

        pct = "{:.1%}".format
        print(f"| {variant} | {len(zips)} | {pct(m('arrived'))} | {pct(m('collision'))} | {pct(m('hit_mine'))} | "
              f"{pct(m('arrived', noisy))} | {pct(m('partner_seen'))} | {pct(m('scripted_safe'))} | "
              f"{pct(m('success <5'))} | {pct(m('success 5-10'))} | {pct(m('success >10'))} | {pct(m('agree'))} | "
              f"{m('Q0'):.3f} | {m('G0'):.3f} | {m('bias_arrived'):+.3f} | {m('bias_mine'):+.3f} | "
              f"{m('bias_collision'):+.3f} | "
              f"{m('bias_other'):+.3f} |", flush=True)


if __name__ == "__main__":
    main(sys.argv[1:])
