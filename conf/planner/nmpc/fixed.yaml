# No throttle optimisation: one constant throttle, as BADGR drives (planner/control/baselines.py).
_target_: planner.control.baselines.FixedThrottle
throttle: 0.5
