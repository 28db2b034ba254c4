# The paper's experiment (section 4.2): 4 agents, a 16x16 field, 15 mines, 2000 trials, reported in
# 100-trial intervals. The learner's ablations (each extension alone, then all three) run without
# the pheromone medium; pcdqn is all three with it; sb3_dqn and qrdqn are external baselines
# (SB3's DQN, sb3-contrib's QRDQN) on the same VecEnv, without pheromone; planner is the ceiling, a
# baseline that sees the whole field (not a learner: it learns nothing); scripted and scripted_pcdqn are the
# same-information references, a fixed rule of each agent's own observation (what a learner's inputs
# allow), without the medium and with pcdqn's. Ten seeds each.
name: paper
env: {n_agents: 4, size: 16, n_mines: 15}
train: {trials: 2000, interval: 100, n_worlds: 1}
variants:
  dqn: {env: {pheromone: false}, algo: {dueling: false, double_q: false, prioritized: false}}
  ddqn: {env: {pheromone: false}, algo: {dueling: false, double_q: true, prioritized: false}}
  dueling: {env: {pheromone: false}, algo: {dueling: true, double_q: false, prioritized: false}}
  per: {env: {pheromone: false}, algo: {dueling: false, double_q: false, prioritized: true}}
  d3qn_per: {env: {pheromone: false}}
  pcdqn: {}
  sb3_dqn: {learner: sb3_dqn, env: {pheromone: false}}
  qrdqn: {learner: qrdqn, env: {pheromone: false}}
  planner: {learner: planner, env: {pheromone: false}}
  scripted: {learner: scripted, env: {pheromone: false}}
  scripted_pcdqn: {extends: pcdqn, learner: scripted}
grid:
  variant: [dqn, ddqn, dueling, per, d3qn_per, pcdqn, sb3_dqn, qrdqn, planner, scripted, scripted_pcdqn]
  seed: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9]
