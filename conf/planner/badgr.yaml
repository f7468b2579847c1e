# BADGR as it plans: MPPI steering over the LSTM ensemble (BADGR's model), a fixed throttle, no
# estimator. The same planner class as hybrid with three boxes swapped.
defaults:
  - hybrid
  - override optimizer: mppi
  - override nmpc: fixed
  - override estimator: measured
  - _self_

checkpoint: models/lstm_h10.pt
