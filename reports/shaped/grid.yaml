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
  timed:
    learner: pcdqn
    env:
      observe_time: true
    algo: {}
  timed_free:
    learner: pcdqn
    env:
      observe_time: true
      timeout_penalty: 0.0
    algo: {}
  nomines:
    learner: pcdqn
    env:
      n_mines: 0
    algo: {}
  timed_nomines:
    learner: pcdqn
    env:
      n_mines: 0
      observe_time: true
    algo: {}
  solo:
    learner: pcdqn
    env:
      n_agents: 1
    algo: {}
  timed_solo:
    learner: pcdqn
    env:
      n_agents: 1
      observe_time: true
    algo: {}
  paper_nomines:
    learner: pcdqn
    env:
      n_mines: 0
      reward: paper
    algo: {}
grid:
  variant:
  - base
  - timed
  - timed_free
  - nomines
  - timed_nomines
  - solo
  - timed_solo
  - paper_nomines
  seed:
  - 0
