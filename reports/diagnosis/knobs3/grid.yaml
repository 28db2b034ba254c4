name: knobs3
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
  lr0003:
    learner: pcdqn
    env:
      attractor_reward: potential
      beta: 0.429
      c: 0.223
      evaporation: 0.165
      patch_radius: 2
      presence: true
      presence_evaporation: 0.965
    algo:
      exploration_fraction: 0.209
      gamma: 0.956
      learning_rate: 0.0003
      target_update_interval: 2003
  lr0002:
    learner: pcdqn
    env:
      attractor_reward: potential
      beta: 0.429
      c: 0.223
      evaporation: 0.165
      patch_radius: 2
      presence: true
      presence_evaporation: 0.965
    algo:
      exploration_fraction: 0.209
      gamma: 0.956
      learning_rate: 0.0002
      target_update_interval: 2003
  lr0001:
    learner: pcdqn
    env:
      attractor_reward: potential
      beta: 0.429
      c: 0.223
      evaporation: 0.165
      patch_radius: 2
      presence: true
      presence_evaporation: 0.965
    algo:
      exploration_fraction: 0.209
      gamma: 0.956
      learning_rate: 0.0001
      target_update_interval: 2003
  lr0003_grad2:
    learner: pcdqn
    env:
      attractor_reward: potential
      beta: 0.429
      c: 0.223
      evaporation: 0.165
      patch_radius: 2
      presence: true
      presence_evaporation: 0.965
    algo:
      exploration_fraction: 0.209
      gamma: 0.956
      learning_rate: 0.0003
      target_update_interval: 2003
      gradient_steps: 2
  lr0003_batch256:
    learner: pcdqn
    env:
      attractor_reward: potential
      beta: 0.429
      c: 0.223
      evaporation: 0.165
      patch_radius: 2
      presence: true
      presence_evaporation: 0.965
    algo:
      exploration_fraction: 0.209
      gamma: 0.956
      learning_rate: 0.0003
      target_update_interval: 2003
      batch_size: 256
  lr0003_eps0:
    learner: pcdqn
    env:
      attractor_reward: potential
      beta: 0.429
      c: 0.223
      evaporation: 0.165
      patch_radius: 2
      presence: true
      presence_evaporation: 0.965
    algo:
      exploration_fraction: 0.209
      gamma: 0.956
      learning_rate: 0.0003
      target_update_interval: 2003
      exploration_final_eps: 0.0
  lr0003_contested:
    learner: pcdqn
    env:
      attractor_reward: potential
      beta: 0.429
      c: 0.223
      evaporation: 0.165
      patch_radius: 2
      presence: true
      presence_evaporation: 0.965
      observe_contested: true
    algo:
      exploration_fraction: 0.209
      gamma: 0.956
      learning_rate: 0.0003
      target_update_interval: 2003
  lr0003_wide512:
    learner: pcdqn
    env:
      attractor_reward: potential
      beta: 0.429
      c: 0.223
      evaporation: 0.165
      patch_radius: 2
      presence: true
      presence_evaporation: 0.965
    algo:
      exploration_fraction: 0.209
      gamma: 0.956
      learning_rate: 0.0003
      target_update_interval: 2003
      net_arch:
      - 512
grid:
  variant:
  - lr0002
  - lr0001
  - lr0003_grad2
  - lr0003_batch256
  - lr0003_eps0
  - lr0003_contested
  - lr0003_wide512
  seed:
  - 0
  - 1
  - 2
