# best trial 68 of study 'tune_d3qn_per': mean success 0.5642
# (use with: sb3-pcdqn grid FILE --override best.yaml, or include: best.yaml)
algo:
  batch_size: 32
  exploration_final_eps: 0.031684300059327125
  exploration_fraction: 0.05723518723328955
  gamma: 0.9866481707086033
  learning_rate: 0.00010915262690206249
  n_steps: 1
  target_update_interval: 417
  train_freq: 2
env:
  lambda_: 1.3440941712770877
