# The paper's hybrid planner (planner/planners/hybrid.py): MHE estimate -> CMA-ES steering over the
# ensemble (BADGR reward) -> throttle NMPC trading speed against the ensemble's uncertainty.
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
goal_tolerance_m: 1.0
slow_radius_m: 3.0            # throttle tapers linearly inside this distance to the goal
image_slow_after_s: 0.5
image_stop_after_s: 1.5
seed: 0                       # seeds the optimizer and the NMPC
threads: 1                    # torch threads of the drive process (null: torch's default)
optimizer:
  _partial_: true             # completed with the planner's seed
nmpc:
  _partial_: true             # completed with the vehicle parameters, the model's horizon and the step
estimator:
  _partial_: true             # completed with the vehicle parameters
