# The hybrid planner with every use of the uncertainty switched off and everything else on: no
# sigma term in the NMPC (beta_sigma 0), no uncertainty in the steering cost, no sigma speed
# limit, the ensemble's mean risk (kappa 0). The stop rule, the expected collision cost, the
# person memory and the recovery stay, so the comparison isolates what the uncertainty buys.
defaults:
  - hybrid
  - _self_

nmpc:
  beta_sigma: 0.0
risk:
  kappa: 0.0
caution:
  weight: 0.0
  speed_limit: false
