# CMA-ES steering search (the cma package, ask/tell, bounds [-1, 1]; planner/control/optimizers.py).
# 32 x 3 fits a 25 ms tick at about 6 ms per ensemble call of 32 plus about 1.5 ms of cma per generation.
_target_: planner.control.optimizers.CMAES
population: 32                # cma popsize: sequences per generation, scored in one ensemble call
iterations: 3                 # most generations per tick (a budget may stop it earlier)
sigma0: 0.4                   # initial step size in steering units (the bounds span 2)
arcs: 5                       # constant arcs over [-1, 1] injected into the first generation (odd, >= 3)
seed: 0                       # seeds the optimizer's own generator (cma samples from it)
