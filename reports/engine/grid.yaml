name: engine
env:
  n_agents: 4
  size: 16
  n_mines: 15
algo: {}
train:
  trials: 2000
  interval: 100
  n_worlds: 1
variants:
  d3qn_per:
    learner: pcdqn
    env:
      pheromone: false
    algo: {}
  pcdqn:
    learner: pcdqn
    env: {}
    algo: {}
grid:
  variant:
  - d3qn_per
  - pcdqn
  seed:
  - 0
  - 1
  - 2
  - 3
  - 4
  - 5
  - 6
  - 7
  - 8
  - 9
