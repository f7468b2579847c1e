# Random shooting, one population: the sampling planner's candidates (planner/control/optimizers.py).
_target_: planner.control.optimizers.RandomShooting
population: 64                # sequences scored in the single ensemble call
steer_noise: 0.25             # per-step std of the random walks around the warm start
arcs: 9                       # constant arcs over [-1, 1] (odd, >= 3)
seed: 0                       # seeds the optimizer's own generator
