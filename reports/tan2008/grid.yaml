name: tan2008
env:
  n_agents: 4
  size: 16
  n_mines: 10
  actions: turn5
algo: {}
train:
  trials: 2000
  interval: 100
  n_worlds: 1
variants:
  pcdqn:
    learner: pcdqn
    env: {}
    algo: {}
  d3qn_per:
    learner: pcdqn
    env:
      pheromone: false
    algo: {}
  planner:
    learner: planner
    env:
      pheromone: false
    algo: {}
grid:
  variant:
  - pcdqn
  - d3qn_per
  - planner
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
