# Throttle NMPC on a per-step sigma(V), risk(V) surrogate fitted to one ensemble query at the
# throttle levels, solved by casadi ipopt (planner/control/nmpc_surrogate.py). The planner passes
# constants, horizon, dt and seed. planner/nmpc=sqpmethod: the same NLP by sqpmethod (qrqp).
_target_: planner.control.nmpc_surrogate.IpoptNMPC
beta_sigma: 1.0               # weight of the uncertainty term (module doc of planner/control/nmpc.py; the paper: 10, which keeps the car slow here: docs/results)
sigma_ref: 0.1                # nats: the term saturates below this uncertainty (null: the tick's least queried sigma)
beta_v: 1.0                   # weight of mean (V / v_max)^2
risk_weight: 2.0              # weight of the mean predicted risk along the plan at the planned speed (0: the paper's J)
v_max: 2.0                    # m/s speed limit (never below what zero throttle can reach); at 3 m/s the model sees obstacles too late
throttle_levels: [0.0, 0.25, 0.5, 0.75, 1.0]   # constant sequences queried for the fit (>= 3 in [0, 1])
risk_limit: null              # per-step obstacle/collision probability cap (soft), e.g. 0.3; null: off
constraint_penalty: 1000.0    # weight of the mean slack of the risk limit (logit units)
ridge: 0.001                  # on slope and curvature of the surrogate fits
nlp:                          # the casadi solve
  max_iter: 100               # a solve that does not converge gives solver_failed and zero throttle
  tol: 1.0e-6
  options: {}                 # extra casadi nlpsol options, e.g. {ipopt.hessian_approximation: limited-memory}
