# Why the pheromone medium does or does not help on the paper's task (4 agents, 16x16, 15 mines,
# 2000 trials): the deposit mode, shared vs per-agent targets, the attractor weight beta, plain DQN
# with the medium, and two changes to the medium that the paper does not have. Five seeds each. The
# reference cells are in the paper grid (grids/paper.yaml, ten seeds): pcdqn (arrival deposit, beta
# 0.160, one shared target), d3qn_per (the same learner without the medium) and dqn (plain DQN
# without the medium); their seeds 0-4 are the runs these cells would repeat (same config, same seeds).
name: findings
env: {n_agents: 4, size: 16, n_mines: 15}
train: {trials: 2000, interval: 100, n_worlds: 1}
variants:
  trail: {env: {deposit: trail}}
  beta0: {env: {beta: 0.0}}
  beta05: {env: {beta: 0.5}}
  targets4: {env: {n_targets: 4}}
  targets4_off: {env: {n_targets: 4, pheromone: false}}
  dqn_pheromone: {algo: {dueling: false, double_q: false, prioritized: false}}
  # not in the paper: the attractor reward in potential-based form, and a floor under which
  # evaporated pheromone stops being an attractor
  potential: {env: {attractor_reward: potential}}
  eps_min01: {env: {eps_min: 0.01}}
grid:
  variant: [trail, beta0, beta05, targets4, targets4_off, dqn_pheromone, potential, eps_min01]
  seed: [0, 1, 2, 3, 4]
