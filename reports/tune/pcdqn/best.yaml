# best trial 43 of study 'tune_pcdqn': mean success 0.7417
# (use with: sb3-pcdqn grid FILE --override best.yaml, or include: best.yaml)
algo:
  batch_size: 64
  exploration_final_eps: 0.005652496153564067
  exploration_fraction: 0.06655510989872421
  gamma: 0.9948982313908078
  learning_rate: 0.00013490358991415953
  n_steps: 1
  target_update_interval: 2083
  train_freq: 2
env:
  beta: 0.475424601314206
  c: 0.7309057265869013
  diffusion: 0.22546590393252344
  evaporation: 0.9594901705703918
  lambda_: 1.4745286746303745
