# One knob at a time from the tuned paper_pcdqn of grids/stigmergy.yaml (the paper's task with the
# patch and presence channel), 3 seeds each. reports/diagnosis/README.md has the command.
name: knobs
env: {n_agents: 4, size: 16, n_mines: 15}
train: {trials: 2000, interval: 100, n_worlds: 1}
variants:
  base:
    env: {attractor_reward: potential, beta: 0.429, c: 0.223, evaporation: 0.165, patch_radius: 2, presence: true, presence_evaporation: 0.965}
    algo: {exploration_fraction: 0.209, gamma: 0.956, learning_rate: 0.00229, target_update_interval: 2003}
  grad2: {extends: base, algo: {gradient_steps: 2}}
  grad4: {extends: base, algo: {gradient_steps: 4}}
  batch256: {extends: base, algo: {batch_size: 256}}
  target500: {extends: base, algo: {target_update_interval: 500}}
  target8000: {extends: base, algo: {target_update_interval: 8000}}
  nstep3: {extends: base, algo: {n_steps: 3}}
  lr0007: {extends: base, algo: {learning_rate: 0.0007}}
  wide512: {extends: base, algo: {net_arch: [512]}}
  deep256x2: {extends: base, algo: {net_arch: [256, 256]}}
  explore01: {extends: base, algo: {exploration_fraction: 0.1}}
  final_eps0: {extends: base, algo: {exploration_final_eps: 0.0}}
  gamma099: {extends: base, algo: {gamma: 0.99}}
grid:
  variant: [base, grad2, grad4, batch256, target500, target8000, nstep3, lr0007, wide512, deep256x2, explore01, final_eps0, gamma099]
  seed: [0, 1, 2]
