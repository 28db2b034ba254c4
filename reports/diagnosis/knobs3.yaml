# Round three of reports/diagnosis/knobs.yaml: from knobs2.yaml's best (learning rate 0.0003), lower rates
# and the changes that helped at 0.0007, one at a time. 3 seeds each; reports/diagnosis/README.md has the command.
name: knobs3
env: {n_agents: 4, size: 16, n_mines: 15}
train: {trials: 2000, interval: 100, n_worlds: 1}
variants:
  lr0003:
    env: {attractor_reward: potential, beta: 0.429, c: 0.223, evaporation: 0.165, patch_radius: 2, presence: true, presence_evaporation: 0.965}
    algo: {exploration_fraction: 0.209, gamma: 0.956, learning_rate: 0.0003, target_update_interval: 2003}
  lr0002: {extends: lr0003, algo: {learning_rate: 0.0002}}
  lr0001: {extends: lr0003, algo: {learning_rate: 0.0001}}
  lr0003_grad2: {extends: lr0003, algo: {gradient_steps: 2}}
  lr0003_batch256: {extends: lr0003, algo: {batch_size: 256}}
  lr0003_eps0: {extends: lr0003, algo: {exploration_final_eps: 0.0}}
  lr0003_contested: {extends: lr0003, env: {observe_contested: true}}
  lr0003_wide512: {extends: lr0003, algo: {net_arch: [512]}}
grid:
  variant: [lr0002, lr0001, lr0003_grad2, lr0003_batch256, lr0003_eps0, lr0003_contested, lr0003_wide512]
  seed: [0, 1, 2]
