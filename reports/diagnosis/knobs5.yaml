# Round five: the distributional head (QR-DQN's quantiles, 50 per action; cures.yaml's lr0007_quantiles)
# with the learning rates that helped the expected-value head, and a shorter exploration phase.
# 3 seeds each; reports/diagnosis/README.md has the command.
name: knobs5
env: {n_agents: 4, size: 16, n_mines: 15}
train: {trials: 2000, interval: 100, n_worlds: 1}
variants:
  q_lr0003:
    env: {attractor_reward: potential, beta: 0.429, c: 0.223, evaporation: 0.165, patch_radius: 2, presence: true, presence_evaporation: 0.965}
    algo: {exploration_fraction: 0.209, gamma: 0.956, learning_rate: 0.0003, target_update_interval: 2003, distributional: true}
  q_lin0001: {extends: q_lr0003, algo: {learning_rate: lin_0.001}}
  q_lin0002: {extends: q_lr0003, algo: {learning_rate: lin_0.002}}
  q_lr0007_explore01: {extends: q_lr0003, algo: {learning_rate: 0.0007, exploration_fraction: 0.1}}
grid:
  variant: [q_lr0003, q_lin0001, q_lin0002, q_lr0007_explore01]
  seed: [0, 1, 2]
