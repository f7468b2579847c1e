# BADGR-style random shooting with the learned ensemble (planner/sampling.py).
_target_: planner.planners.sampling.SamplingPlanner
checkpoint: ${checkpoint}
goal: ${goal}
goal_latlon: ${goal_latlon}
candidates: 64                # steering sequences scored per tick, in one ensemble call
throttle: 0.5
extra_throttles: []           # more throttle levels, each scored with every steering candidate, e.g. [0.25, 0.0]
steer_noise: 0.25             # per-step std of the random walks around the last plan
goal_weight: 1.0              # predicted final distance to the goal / current distance
collision_weight: 4.0         # mean predicted collision probability over the horizon
collision_over_steps: mean    # or max: the most likely collision step sets the collision term
uncertainty_weight: 2.0       # mean collision + event mutual information (nats)
event_costs: {}               # class name -> weight of its mean predicted probability, on the command line +planner.event_costs.human=4
scored_steps: null            # score only the first K predicted steps (null: all of the model's horizon)
taper:                        # where the throttle tapers (planner/planners/base.py ThrottleTaper)
  goal_tolerance_m: 1.0       # status at_goal (neutral) this close to the goal
  slow_radius_m: 3.0          # throttle tapers linearly inside this distance to the goal
  image_slow_after_s: 0.5     # a camera frame older than this slows the car...
  image_stop_after_s: 1.5     # ...and one this old stops it
seed: 0
threads: 1                    # torch threads of the drive process (null: torch's default)
device: cpu                   # where the ensemble runs: cpu, cuda, cuda:N, or auto (a GPU when torch sees one)
