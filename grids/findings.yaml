# Why the pheromone medium does or does not help on the paper's task (4 agents, 16x16, 15 mines,
# 2000 trials): the deposit mode, shared vs per-agent targets, the attractor weight beta, and the
# learner (plain DQN vs D3QN-PER) with and without the medium. Five seeds each; the paper grid
# (grids/paper.yaml) has ten seeds of pcdqn and of the ablations.
name: findings
env: {n_agents: 4, size: 16, n_mines: 15}
train: {trials: 2000, interval: 100, n_worlds: 1}
variants:
  pcdqn: {}
  d3qn_per: {env: {pheromone: false}}
  trail: {env: {deposit: trail}}
  beta0: {env: {beta: 0.0}}
  beta05: {env: {beta: 0.5}}
  targets4: {env: {n_targets: 4}}
  targets4_off: {env: {n_targets: 4, pheromone: false}}
  dqn_pheromone: {algo: {dueling: false, double_q: false, prioritized: false}}
  dqn: {env: {pheromone: false}, algo: {dueling: false, double_q: false, prioritized: false}}
grid:
  variant: [pcdqn, d3qn_per, trail, beta0, beta05, targets4, targets4_off, dqn_pheromone, dqn]
  seed: [0, 1, 2, 3, 4]
