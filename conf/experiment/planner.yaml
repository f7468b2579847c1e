# @package _global_
# Which planner drives best, in and out of distribution? Each planner drives its own shipped model
# (badgr: MPPI and a fixed throttle over the LSTM ensemble; the others: the transformer ensemble;
# `checkpoint=FILE` makes every learned planner drive FILE), two planner seeds, on default and ood
# worlds, closed loop (tools.evaluate_drive).
#   python -m tools.study -m +experiment=planner hydra/launcher=joblib
# Full size: add drive.worlds=80 (ood: drive.worlds=40) and planner_seed=0,1,2.
name: planner
stages: [evaluate_drive]
hydra:
  sweeper:
    params:
      planner: hybrid,hybrid_no_uncertainty,badgr,sampling,pursuit
      planner_seed: 0,1
      vehicle.world: default,ood
