"""Can the learners' network hold the scripted policy? Supervised imitation, then greedy trials.

Run from the repository root: ``python reports/diagnosis/imitate.py > reports/diagnosis/imitation.md``
(about 10 minutes on 2 cores). For each task (an env of ``grids/stigmergy.yaml``), the learners' online
network (``DuelingQNetwork``: the same observation, the ``net_arch`` trunk and the dueling head of eq. 5)
is trained to pick the scripted policy's action, its Q-values read as logits of a cross-entropy loss.
The states come from DAgger (Ross et al. 2011): round 0 plays the scripted policy with 10% random actions,
later rounds play the network itself (greedy, 5% random actions), and every visited state is labelled with
the scripted policy's action and kept. Greedy and 2%-epsilon success (the training runs' final epsilon,
at which the grids' "final success" is measured) are then measured on 2000 trials of layouts no training
state came from, beside the scripted policy's own on the same layouts.
"""

from __future__ import annotations

import argparse

import numpy as np
import torch as th

from sb3_pcdqn.baselines.scripted_policy import ObservationLayout, scripted_actions
from sb3_pcdqn.dqn.policies import DuelingDQNPolicy
from sb3_pcdqn.envs.config import MinefieldConfig
from sb3_pcdqn.envs.records import finished_trials
from sb3_pcdqn.envs.vec_env import MinefieldVecEnv
from sb3_pcdqn.experiments.schema.grid_file import load_grid
from sb3_pcdqn.grids import resolve

TASKS = {  # task: the grids/stigmergy.yaml variant whose env it is
    "paper's task, medium off": "paper_d3qn_per",
    "paper's task, patch and presence": "paper_pcdqn",
    "hidden target, medium on": "hidden_pcdqn",
}
OUTCOMES = ("arrived", "hit_mine", "collision", "timeout")
N_WORLDS = 16
TRAIN_SEED, TEST_SEED = 7000, 8000  # no shipped grid, tuning or scripted-policy seed uses these


def task_env(variant: str) -> MinefieldConfig:
    grid = load_grid(resolve("stigmergy"))
    return next(run.env for run in grid.runs() if run.cell["variant"] == variant)


def play(config: MinefieldConfig, act, trials: int, seed: int, eps: float, rng: np.random.Generator,
         keep: bool = False) -> tuple[dict[str, float], np.ndarray | None, np.ndarray | None]:
    """Outcome shares of ``trials`` trials played by ``act`` (obs -> actions) with ``eps`` random actions;
    with ``keep``, the live agents' observations and the scripted policy's actions there."""
    env = MinefieldVecEnv(config, n_worlds=N_WORLDS, seed=seed)
    layout = ObservationLayout.of(config)
    obs, done, states, labels = env.reset(), [], [], []
    while len(done) < trials:
        live = ~env.padding_mask
        actions = act(obs)
        if keep:
            states.append(obs[live].copy())
            labels.append(scripted_actions(obs, layout)[live])
        explore = rng.random(len(actions)) < eps
        actions = np.where(explore, rng.integers(0, env.action_space.n, len(actions)), actions)
        obs, _, _, infos = env.step(actions)
        done += finished_trials(infos)
    agents = sum(t.n_agents for t in done[:trials])
    shares = {k: 100.0 * sum(getattr(t, k) for t in done[:trials]) / agents for k in OUTCOMES}
    if not keep:
        return shares, None, None
    return shares, np.concatenate(states), np.concatenate(labels)


def fit(q_net: th.nn.Module, x: np.ndarray, y: np.ndarray, epochs: int, rng: np.random.Generator) -> float:
    """Cross-entropy epochs of Adam (lr 1e-3, batch 256) on (x, y); the last epoch's accuracy."""
    opt = th.optim.Adam(q_net.parameters(), lr=1e-3)
    xt, yt = th.as_tensor(x), th.as_tensor(y, dtype=th.long)
    correct = 0
    for _ in range(epochs):
        correct = 0
        for idx in np.array_split(rng.permutation(len(x)), max(1, len(x) // 256)):
            logits = q_net(xt[idx])
            loss = th.nn.functional.cross_entropy(logits, yt[idx])
            opt.zero_grad()
            loss.backward()
            opt.step()
            correct += int((logits.argmax(1) == yt[idx]).sum())
    return correct / len(x)


def imitate(config: MinefieldConfig, net_arch: list[int], rounds: int, trials: int, epochs: int,
            seed: int) -> dict:
    th.manual_seed(seed)
    rng = np.random.default_rng(seed)
    env = MinefieldVecEnv(config, n_worlds=1, seed=0)
    policy = DuelingDQNPolicy(env.observation_space, env.action_space, lr_schedule=lambda _: 1e-3,
                              net_arch=net_arch)
    q_net = policy.q_net
    layout = ObservationLayout.of(config)

    def scripted(obs: np.ndarray) -> np.ndarray:
        return scripted_actions(obs, layout)

    def greedy(obs: np.ndarray) -> np.ndarray:
        with th.no_grad():
            return q_net(th.as_tensor(obs)).argmax(1).numpy()

    xs, ys, accuracy = [], [], 0.0
    for r in range(rounds):
        actor, eps = (scripted, 0.10) if r == 0 else (greedy, 0.05)
        _, x, y = play(config, actor, trials, TRAIN_SEED + r, eps, rng, keep=True)
        xs.append(x)
        ys.append(y)
        accuracy = fit(q_net, np.concatenate(xs), np.concatenate(ys), epochs, rng)
    # held-out agreement: states the scripted policy visits on the test layouts
    _, hx, hy = play(config, scripted, 500, TEST_SEED + 1, 0.0, rng, keep=True)
    agreement = float((greedy(hx) == hy).mean())
    return {"states": sum(len(x) for x in xs), "train_accuracy": accuracy, "agreement": agreement,
            "greedy": play(config, greedy, 2000, TEST_SEED, 0.0, rng)[0],
            "eps": play(config, greedy, 2000, TEST_SEED, 0.02, rng)[0]}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=4)
    parser.add_argument("--trials", type=int, default=1500, help="trials played per DAgger round")
    parser.add_argument("--epochs", type=int, default=8)
    args = parser.parse_args()
    th.set_num_threads(1)
    print(f"DAgger: {args.rounds} rounds of {args.trials} trials in {N_WORLDS} worlds (layout seeds "
          f"{TRAIN_SEED}..), {args.epochs} epochs over all states after each round; 2000 test trials on "
          f"layout seed {TEST_SEED}. Shares of agents; 'agreement' is the share of the scripted policy's "
          f"own states (500 trials, seed {TEST_SEED + 1}) where the network picks its action.\n")
    print("| task | policy | states | train acc. | agreement | greedy: arrived | mine | collision | time-out "
          "| eps 0.02: arrived | collision |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for name, variant in TASKS.items():
        config = task_env(variant)
        layout = ObservationLayout.of(config)
        rng = np.random.default_rng(0)
        ref = [play(config, lambda o, lay=layout: scripted_actions(o, lay), 2000, TEST_SEED, e, rng)[0]
               for e in (0.0, 0.02)]
        print(f"| {name} | scripted | | | | {ref[0]['arrived']:.2f}% | {ref[0]['hit_mine']:.2f}% | "
              f"{ref[0]['collision']:.2f}% | {ref[0]['timeout']:.2f}% | {ref[1]['arrived']:.2f}% | "
              f"{ref[1]['collision']:.2f}% |", flush=True)
        for net_arch in ([256], [256, 256]):
            r = imitate(config, net_arch, args.rounds, args.trials, args.epochs, seed=0)
            g, e = r["greedy"], r["eps"]
            print(f"| {name} | network {net_arch} | {r['states']} | {100 * r['train_accuracy']:.1f}% | "
                  f"{100 * r['agreement']:.1f}% | {g['arrived']:.2f}% | {g['hit_mine']:.2f}% | "
                  f"{g['collision']:.2f}% | {g['timeout']:.2f}% | {e['arrived']:.2f}% | {e['collision']:.2f}% |",
                  flush=True)


if __name__ == "__main__":
    main()
