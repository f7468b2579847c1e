# No estimation: the measurement is the state, the dynamics file's parameters stay (planner/control/baselines.py).
_target_: planner.control.baselines.MeasuredState
