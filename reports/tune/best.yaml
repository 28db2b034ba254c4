# best trial 55 of study 'tune-short': mean success 0.4997
# (use with: sb3-pcdqn grid FILE --override best.yaml, or include: best.yaml)
algo:
  learning_rate: 0.001845481631315543
env:
  beta: 0.16037171375450607
  c: 0.23194099894977926
  evaporation: 0.8617464429411285
  lambda_: 0.26827413315855914
  sigma: 0.02413991749084246
  stop_penalty: 0.062443831619366987
  turn_penalty: 0.053777967216334044
