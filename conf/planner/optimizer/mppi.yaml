# MPPI steering search with BADGR's time-smoothed noise (planner/control/optimizers.py).
_target_: planner.control.optimizers.MPPI
population: 32                # sequences per iteration, scored in one ensemble call
iterations: 3                 # most iterations per tick (a budget may stop it earlier)
temperature: 0.2              # lambda of the exp(-cost / lambda) weights, in cost units (BADGR: 0.02 x H on summed costs)
noise_std: 0.5                # per-step std of the noise before smoothing
smoothing: 0.6                # beta: noise_t = beta e_t + (1 - beta) noise_{t-1}; 1 = unfiltered (BADGR: 0.6)
arcs: 5                       # constant arcs over [-1, 1] in the first population (odd, >= 3)
seed: 0                       # seeds the optimizer's own generator
