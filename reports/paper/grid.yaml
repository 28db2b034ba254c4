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
  scripted_dqn:
    learner: scripted
    env:
      size: 16
      n_agents: 4
      n_mines: 15
      n_targets: 1
      max_steps: 30
      sense_range: 5
      actions: compass8
      min_start_distance: 4
      id_encoding: onehot
      turn_penalty: 0.0538
      stop_penalty: 0.0624
      sigma: 0.0241
      lambda_: 0.268
      beta: 0.16
      pheromone: false
      deposit: arrival
      evaporation: 0.862
      diffusion: 0.05
      eps_0: 1.0
      eps_min: 0.0
      eps_max: 10.0
      gauss_a: 1.0
      gauss_b: 0.0
      c: 0.232
      attractor_rule: argmax
      attractor_reward: paper
      potential_gamma: 0.99
      reward: paper
      timeout_penalty: 1.0
      observe_time: false
      target_visibility: always
      target_radius: 5
      presence: false
      presence_evaporation: 0.5
      patch_radius: 0
    algo: {}
  scripted_pcdqn:
    learner: scripted
    env:
      size: 16
      n_agents: 4
      n_mines: 15
      n_targets: 1
      max_steps: 30
      sense_range: 5
      actions: compass8
      min_start_distance: 4
      id_encoding: onehot
      turn_penalty: 0.0538
      stop_penalty: 0.0624
      sigma: 0.0241
      lambda_: 0.268
      beta: 0.16
      pheromone: true
      deposit: arrival
      evaporation: 0.862
      diffusion: 0.05
      eps_0: 1.0
      eps_min: 0.0
      eps_max: 10.0
      gauss_a: 1.0
      gauss_b: 0.0
      c: 0.232
      attractor_rule: argmax
      attractor_reward: paper
      potential_gamma: 0.99
      reward: paper
      timeout_penalty: 1.0
      observe_time: false
      target_visibility: always
      target_radius: 5
      presence: false
      presence_evaporation: 0.5
      patch_radius: 0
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
  - scripted_dqn
  - scripted_pcdqn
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
