name: paper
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
  dqn:
    learner: pcdqn
    env:
      pheromone: false
    algo:
      dueling: false
      double_q: false
      prioritized: false
  ddqn:
    learner: pcdqn
    env:
      pheromone: false
    algo:
      dueling: false
      double_q: true
      prioritized: false
  dueling:
    learner: pcdqn
    env:
      pheromone: false
    algo:
      dueling: true
      double_q: false
      prioritized: false
  per:
    learner: pcdqn
    env:
      pheromone: false
    algo:
      dueling: false
      double_q: false
      prioritized: true
  d3qn_per:
    learner: pcdqn
    env:
      pheromone: false
    algo: {}
  pcdqn:
    learner: pcdqn
    env: {}
    algo: {}
  sb3_dqn:
    learner: sb3_dqn
    env:
      pheromone: false
    algo: {}
  qrdqn:
    learner: qrdqn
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
  - dqn
  - ddqn
  - dueling
  - per
  - d3qn_per
  - pcdqn
  - sb3_dqn
  - qrdqn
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
