# Bring-up planner: pure pursuit straight to the goal at a fixed throttle.
_target_: planner.planners.pursuit.PursuitPlanner
goal: ${goal}
goal_latlon: ${goal_latlon}
throttle: 0.3
wheelbase_m: 0.33
max_steer_rad: 0.55           # steering angle at steer = 1 (the sim racecar's max_steer_rad)
lookahead_m: 3.0
require_camera: false         # true: stale/missing camera frames slow the car and stop it (taper.image_*)
taper:                        # where the throttle tapers (planner/planners/base.py ThrottleTaper)
  goal_tolerance_m: 1.0       # status at_goal (neutral) this close to the goal
  slow_radius_m: 3.0          # throttle tapers linearly inside this distance to the goal
  image_slow_after_s: 0.5     # a camera frame older than this slows the car...
  image_stop_after_s: 1.5     # ...and one this old stops it
