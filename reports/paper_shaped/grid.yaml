name: paper_shaped
env:
  n_agents: 4
  size: 16
  n_mines: 15
  reward: shaped
  observe_time: true
  lambda_: 1.34
algo:
  learning_rate: 0.000109
  target_update_interval: 417
  exploration_fraction: 0.0572
  exploration_final_eps: 0.0317
  batch_size: 32
  train_freq: 2
  n_steps: 1
  gamma: 0.987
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
    env:
      lambda_: 1.47
      beta: 0.475
      evaporation: 0.959
      diffusion: 0.225
      c: 0.731
    algo:
      learning_rate: 0.000135
      target_update_interval: 2083
      exploration_fraction: 0.0666
      exploration_final_eps: 0.00565
      batch_size: 64
      gamma: 0.995
  pcdqn_off:
    learner: pcdqn
    env:
      pheromone: false
      lambda_: 1.47
      beta: 0.475
      evaporation: 0.959
      diffusion: 0.225
      c: 0.731
    algo:
      learning_rate: 0.000135
      target_update_interval: 2083
      exploration_fraction: 0.0666
      exploration_final_eps: 0.00565
      batch_size: 64
      gamma: 0.995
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
  - pcdqn_off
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
