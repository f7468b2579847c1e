# @package _global_
# How sensitive is the hybrid planner to its uncertainty weight? beta_sigma over a grid, two planner
# seeds, closed loop. A key given on the command line joins the sweep, or replaces this file's sweep of it:
#   python -m tools.study -m +experiment=sensitivity hydra/launcher=joblib
#   python -m tools.study -m +experiment=sensitivity planner.nmpc.beta_sigma=1 planner.nmpc.beta_v=0.5,1,2
#   python -m tools.study -m +experiment=sensitivity planner.nmpc.beta_sigma=1 planner/optimizer=cmaes,cem,mppi
#   python -m tools.study -m +experiment=sensitivity planner.nmpc.beta_sigma=1 planner/nmpc=ipopt,cmaes
# Full size: add drive.worlds=80 planner_seed=0,1,2.
name: sensitivity
stages: [evaluate_drive]
defaults:
  - override /planner: hybrid
hydra:
  sweeper:
    params:
      planner.nmpc.beta_sigma: 0,0.3,1,3,10
      planner_seed: 0,1
