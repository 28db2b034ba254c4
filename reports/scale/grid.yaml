name: scale
env:
  id_encoding: scalar
algo: {}
train:
  trials: 1000
  interval: 100
  n_worlds: 1
variants:
  field16:
    learner: pcdqn
    env:
      size: 16
      n_mines: 15
      max_steps: 30
    algo: {}
  field32:
    learner: pcdqn
    env:
      size: 32
      n_mines: 60
      max_steps: 60
    algo: {}
  field64:
    learner: pcdqn
    env:
      size: 64
      n_mines: 240
      max_steps: 120
    algo: {}
  planner16:
    learner: planner
    env:
      size: 16
      n_mines: 15
      max_steps: 30
    algo: {}
  planner32:
    learner: planner
    env:
      size: 32
      n_mines: 60
      max_steps: 60
    algo: {}
  planner64:
    learner: planner
    env:
      size: 64
      n_mines: 240
      max_steps: 120
    algo: {}
grid:
  variant:
  - field16
  - field32
  - field64
  - planner16
  - planner32
  - planner64
  env.n_agents:
  - 4
  - 16
  - 64
  env.pheromone:
  - true
  - false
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
