name: findings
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
  trail:
    learner: pcdqn
    env:
      deposit: trail
    algo: {}
  beta0:
    learner: pcdqn
    env:
      beta: 0.0
    algo: {}
  beta05:
    learner: pcdqn
    env:
      beta: 0.5
    algo: {}
  targets4:
    learner: pcdqn
    env:
      n_targets: 4
    algo: {}
  targets4_off:
    learner: pcdqn
    env:
      n_targets: 4
      pheromone: false
    algo: {}
  dqn_pheromone:
    learner: pcdqn
    env: {}
    algo:
      dueling: false
      double_q: false
      prioritized: false
  potential:
    learner: pcdqn
    env:
      attractor_reward: potential
    algo: {}
  eps_min01:
    learner: pcdqn
    env:
      eps_min: 0.01
    algo: {}
grid:
  variant:
  - trail
  - beta0
  - beta05
  - targets4
  - targets4_off
  - dqn_pheromone
  - potential
  - eps_min01
  seed:
  - 0
  - 1
  - 2
  - 3
  - 4
