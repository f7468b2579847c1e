# Throttle NMPC by CMA-ES on the exact ensemble answers (planner/control/nmpc_cmaes.py): one query
# at the throttle levels, then one per generation. The planner passes constants, horizon, dt and seed.
_target_: planner.control.nmpc_cmaes.CMAESNMPC
beta_sigma: 1.0               # weight of the uncertainty term (module doc of planner/control/nmpc.py; the paper: 10, which keeps the car slow here: docs/results)
sigma_ref: 0.1                # nats: the term saturates below this uncertainty (null: the tick's least queried sigma)
beta_v: 1.0                   # weight of mean (V / v_max)^2
risk_weight: 2.0              # weight of the mean predicted risk along the plan at the planned speed (0: the paper's J)
v_max: 2.0                    # m/s speed limit (never below what zero throttle can reach); at 3 m/s the model sees obstacles too late
throttle_levels: [0.0, 0.25, 0.5, 0.75, 1.0]   # constant sequences of the first query (>= 3 in [0, 1])
risk_limit: null              # per-step obstacle/collision probability cap (soft), e.g. 0.3; null: off
constraint_penalty: 1000.0    # weight of the mean excess over the speed limit (/ v_max) and the risk limit (logit)
cma:                          # the search (the cma package, ask/tell)
  population: 24              # sequences per generation: one ensemble call each
  generations: 10
  sigma0: 0.1                 # initial step size, throttle units
