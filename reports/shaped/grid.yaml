name: pilot
env:
  n_agents: 4
  size: 16
  n_mines: 15
  reward: shaped
  pheromone: false
algo: {}
train:
  trials: 2000
  interval: 100
  n_worlds: 1
variants:
  base:
    learner: pcdqn
    env: {}
    algo: {}
  solo:
    learner: pcdqn
    env:
      n_agents: 1
    algo: {}
  nomines:
    learner: pcdqn
    env:
      n_mines: 0
    algo: {}
  paper_nomines:
    learner: pcdqn
    env:
      n_mines: 0
      reward: paper
    algo: {}
  g95:
    learner: pcdqn
    env: {}
    algo:
      gamma: 0.95
  g90:
    learner: pcdqn
    env:
      turn_penalty: 0.01
      stop_penalty: 0.01
      sigma: 0.01
    algo:
      gamma: 0.9
grid:
  variant:
  - base
  - solo
  - nomines
  - paper_nomines
  - g95
  - g90
  seed:
  - 0
