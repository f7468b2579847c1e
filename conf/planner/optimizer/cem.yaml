# Cross-entropy method steering search (planner/control/optimizers.py).
_target_: planner.control.optimizers.CEM
population: 32                # sequences per iteration, scored in one ensemble call
iterations: 3                 # most iterations per tick (a budget may stop it earlier)
elite_fraction: 0.125         # share of the cheapest sequences the Gaussian is refit to (4 of 32)
alpha: 0.1                    # weight kept on the old mean and std at each refit
initial_std: 0.5              # per-step std of the first population around the warm start
min_std: 0.05                 # floor of the per-step std
arcs: 5                       # constant arcs over [-1, 1] in the first population (odd, >= 3)
seed: 0                       # seeds the optimizer's own generator
