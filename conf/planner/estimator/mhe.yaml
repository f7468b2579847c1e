# Moving horizon estimation of the state [X, Y, psi, V, phi] and drifting parameters
# (planner/control/estimation.py; casadi, built once, warm-started every tick).
_target_: planner.control.estimation.MovingHorizonEstimator
window: 10                    # measurements in the window (2 s at 5 Hz)
estimated: [Cm1, Cr0]         # parameters re-estimated every tick (motor gain, rolling resistance)
solver: gauss_newton
max_iterations: 20
