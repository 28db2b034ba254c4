# The original minefield navigation task of Tan et al. (2008): agents turn (-90/-45/0/+45/+90
# degrees) then move, 10 mines on a 16x16 field, a shared target, 30-step trials. planner is the
# ceiling: a baseline that sees the whole field (not a learner); scripted and scripted_pcdqn the
# same-information references, a fixed rule of each agent's own observation (docs/baselines.md).
name: tan2008
env: {n_agents: 4, size: 16, n_mines: 10, actions: turn5}
train: {trials: 2000, interval: 100, n_worlds: 1}
variants:
  pcdqn: {}
  d3qn_per: {env: {pheromone: false}}
  planner: {learner: planner, env: {pheromone: false}}
  scripted: {learner: scripted, env: {pheromone: false}}
  scripted_pcdqn: {extends: pcdqn, learner: scripted}
grid:
  variant: [pcdqn, d3qn_per, planner, scripted, scripted_pcdqn]
  seed: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9]
