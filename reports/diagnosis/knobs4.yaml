# Round four of reports/diagnosis/knobs.yaml: a learning rate that starts high and falls (rl-zoo3's lin_:
# linear to 0 over the run), for a fast start without the late stall of a high constant rate; and a
# shorter exploration phase. 3 seeds each; reports/diagnosis/README.md has the command.
name: knobs4
env: {n_agents: 4, size: 16, n_mines: 15}
train: {trials: 2000, interval: 100, n_worlds: 1}
variants:
  lin0001:
    env: {attractor_reward: potential, beta: 0.429, c: 0.223, evaporation: 0.165, patch_radius: 2, presence: true, presence_evaporation: 0.965}
    algo: {exploration_fraction: 0.209, gamma: 0.956, learning_rate: lin_0.001, target_update_interval: 2003}
  lin0002: {extends: lin0001, algo: {learning_rate: lin_0.002}}
  lin0001_explore01: {extends: lin0001, algo: {exploration_fraction: 0.1}}
  lin0002_explore01: {extends: lin0001, algo: {learning_rate: lin_0.002, exploration_fraction: 0.1}}
grid:
  variant: [lin0001, lin0002, lin0001_explore01, lin0002_explore01]
  seed: [0, 1, 2]
