name: knobs2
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
  lr0007:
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
      learning_rate: 0.0007
      target_update_interval: 2003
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
  lr00045:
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
      learning_rate: 0.00045
      target_update_interval: 2003
  lr0007_grad2:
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
      learning_rate: 0.0007
      target_update_interval: 2003
      gradient_steps: 2
  lr00035_grad2:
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
      learning_rate: 0.00035
      target_update_interval: 2003
      gradient_steps: 2
  lr0007_deep256x2:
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
      learning_rate: 0.0007
      target_update_interval: 2003
      net_arch:
      - 256
      - 256
  lr0007_wide512:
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
      learning_rate: 0.0007
      target_update_interval: 2003
      net_arch:
      - 512
  lr0007_batch256:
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
      learning_rate: 0.0007
      target_update_interval: 2003
      batch_size: 256
  lr0007_gamma099:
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
      gamma: 0.99
      learning_rate: 0.0007
      target_update_interval: 2003
  lr0007_eps0:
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
      learning_rate: 0.0007
      target_update_interval: 2003
      exploration_final_eps: 0.0
grid:
  variant:
  - lr0003
  - lr00045
  - lr0007_grad2
  - lr00035_grad2
  - lr0007_deep256x2
  - lr0007_wide512
  - lr0007_batch256
  - lr0007_gamma099
  - lr0007_eps0
  seed:
  - 0
  - 1
  - 2
