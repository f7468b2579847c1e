# BADGR as it plans: MPPI steering over the LSTM ensemble (BADGR's model), a fixed throttle, no
# estimator, none of the hybrid's last layers. The same planner class as hybrid with boxes swapped.
defaults:
  - hybrid
  - override optimizer: mppi
  - override nmpc: fixed
  - override estimator: measured
  - _self_

checkpoint: models/lstm_h10.pt
risk: null                    # BADGR's reward alone scores the steering
risk_weight: 0.0
berth_m: 0.0
caution: null
stop_rule: null
person_memory: null
recovery: null
