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
grid:
  variant:
  - sb3_dqn
  - qrdqn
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
