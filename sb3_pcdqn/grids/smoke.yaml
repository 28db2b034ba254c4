# A grid that finishes in seconds: two variants x two seeds on a tiny field (used by the tests).
name: smoke
env: {size: 8, n_agents: 2, n_mines: 3, max_steps: 20}
algo: {learning_starts: 200, buffer_size: 5000, batch_size: 32, target_update_interval: 500}
train: {trials: 60, interval: 20, n_worlds: 2}
variants:
  pcdqn: {}
  d3qn_per: {env: {pheromone: false}}
grid:
  variant: [pcdqn, d3qn_per]
  seed: [0, 1]
