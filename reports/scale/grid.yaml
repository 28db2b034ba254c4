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
  scripted_field16:
    learner: scripted
    env:
      size: 16
      n_mines: 15
      n_targets: 1
      max_steps: 30
      sense_range: 5
      actions: compass8
      min_start_distance: 4
      id_encoding: scalar
      turn_penalty: 0.0538
      stop_penalty: 0.0624
      sigma: 0.0241
      lambda_: 0.268
      beta: 0.16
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
  scripted_field32:
    learner: scripted
    env:
      size: 32
      n_mines: 60
      n_targets: 1
      max_steps: 60
      sense_range: 5
      actions: compass8
      min_start_distance: 4
      id_encoding: scalar
      turn_penalty: 0.0538
      stop_penalty: 0.0624
      sigma: 0.0241
      lambda_: 0.268
      beta: 0.16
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
  scripted_field64:
    learner: scripted
    env:
      size: 64
      n_mines: 240
      n_targets: 1
      max_steps: 120
      sense_range: 5
      actions: compass8
      min_start_distance: 4
      id_encoding: scalar
      turn_penalty: 0.0538
      stop_penalty: 0.0624
      sigma: 0.0241
      lambda_: 0.268
      beta: 0.16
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
  - field16
  - field32
  - field64
  - planner16
  - planner32
  - planner64
  - scripted_field16
  - scripted_field32
  - scripted_field64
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
