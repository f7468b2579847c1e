# The paper's hybrid planner (planner/planners/hybrid.py): MHE estimate -> CMA-ES steering over the
# ensemble (BADGR reward, risk and uncertainty) -> throttle NMPC trading speed against the expected
# collision cost and the ensemble's uncertainty -> stop rule -> backup recovery.
# Every stage is its own config group: planner/optimizer=cem, planner/nmpc=cmaes, ... swap one box.
defaults:
  - optimizer: cmaes
  - nmpc: ipopt
  - estimator: mhe
  - reward: badgr
  - _self_

_target_: planner.planners.hybrid.HybridPlanner
checkpoint: ${checkpoint}
dynamics: models/dynamics.yaml   # vehicle parameters fitted by python -m tools.identify (null: the paper's)
goal: ${goal}
goal_latlon: ${goal_latlon}
stride: 1                     # plan steps of stride x 0.2 s (2, 3: the model's 2x / 3x speed)
horizon: null                 # must equal the checkpoint's horizon when given
uncertainty: [event_mi, collision_mi]   # Prediction.uncertainty() terms summed into the NMPC's sigma
steering_throttle: 0.5        # throttle the steering is scored at before the first NMPC plan
deadline_s: ${deadline_s}     # longer ticks give the safe command (zero throttle, last steering); null: none
nmpc_reserve_s: 0.02          # the steering optimizer's budget is the deadline less this
taper:                        # where the throttle tapers (planner/planners/base.py ThrottleTaper)
  goal_tolerance_m: 1.0       # status at_goal (neutral) this close to the goal
  slow_radius_m: 3.0          # throttle tapers linearly inside this distance to the goal
  image_slow_after_s: 0.5     # a camera frame older than this slows the car...
  image_stop_after_s: 1.5     # ...and one this old stops it
seed: 0                       # seeds the optimizer and the NMPC
threads: 1                    # torch threads of the drive process (null: torch's default)
device: cpu                   # where the ensemble runs: cpu, cuda, cuda:N, or auto (a GPU when torch sees one)
risk_weight: 1.0              # steering cost per unit of summed risk-averse obstacle risk (on top of BADGR's reward)
berth_m: 1.0                  # a scored path within this of the chosen one lends it its predicted person risk
# The last layers (planner/control/safety.py, caution.py); a study swaps or tunes one by override,
# e.g. planner.stop_rule.threshold=0.6, planner.risk.kappa=0, planner.recovery=null.
risk:                         # per-step obstacle risk: mean + kappa x std over the members
  _target_: planner.control.safety.RiskModel
  kappa: 1.0
  person_weight: 1.5          # a predicted person counts 1.5 times its probability
caution:                      # uncertainty against the checkpoint's in-distribution quantile
  _target_: planner.control.caution.UncertaintyCaution
  weight: 0.3                 # steering cost per step at the reference sigma
  level: 0.95                 # the reference: this quantile of the validation split's sigma, per step
  cap: 10.0
  speed_limit: true           # the speed limit falls with sigma above the reference
  v_max: ${..nmpc.v_max}
  v_min: 1.0                  # m/s at high_ratio x the reference and beyond
  high_ratio: 8.0
  steps: 3                    # of the chosen plan whose sigma sets the limit
  fallback_sigma: 0.1         # nats, for a checkpoint without quantiles (a warning says so)
stop_rule:                    # brake for a predicted obstacle within the stopping distance
  _target_: planner.control.safety.StopRule
  threshold: 0.5
  creep_risk: 0.35            # from this risk up to the threshold the car crawls...
  creep_mps: 0.5              # ...no faster than this
  reaction_s: 0.3
  brake_decel_mps2: 5.0       # below the racecar's 9 (drag brake 4 + brake 5): loose ground
  margin_m: 0.3
  min_steps: 2
person_memory:                # walking pace while a person seen near the path may still walk into it
  _target_: planner.control.safety.PersonMemory
  threshold: 0.5             # of the person's probability near the path (risk-averse)
  hold_s: 2.0
  speed_mps: 1.5              # at the threshold, down to 40% of it at certainty
recovery:                     # back off with the wheel that turns the nose toward the way out
  _target_: planner.control.safety.BackupRecovery
  stuck_s: 1.0                # blocked this long at a standstill...
  person_wait_s: 4.0          # ...or this long when a person blocks the way (they walk on)
  backup_s: 2.5                # about 1.5 m back with full lock: the nose turns 60-80 degrees
  throttle: -0.6
  speed_mps: 0.6              # backing no faster than this (the camera looks forward)
  max_tries: 4
  cooldown_s: 1.0
  detour_s: 3.0               # after a backup the car aims this long...
  detour_deg: 60.0            # ...this far off the goal toward the way out
optimizer:
  _partial_: true             # completed with the planner's seed
nmpc:
  _partial_: true             # completed with the vehicle parameters, the model's horizon and the step
estimator:
  _partial_: true             # completed with the vehicle parameters
