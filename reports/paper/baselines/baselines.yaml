# The two external baselines of grids/paper.yaml (SB3's DQN, sb3-contrib's QRDQN), run again once their
# replay buffer stopped storing the VecEnv's padding rows. Everything else is grids/paper.yaml's: the
# same name (so the same run ids), env, train settings, variants and ten seeds.
name: paper
env: {n_agents: 4, size: 16, n_mines: 15}
train: {trials: 2000, interval: 100, n_worlds: 1}
variants:
  sb3_dqn: {learner: sb3_dqn, env: {pheromone: false}}
  qrdqn: {learner: qrdqn, env: {pheromone: false}}
grid:
  variant: [sb3_dqn, qrdqn]
  seed: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9]
