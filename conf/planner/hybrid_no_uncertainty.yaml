# The hybrid planner without its uncertainty term (beta_sigma = 0): the NMPC drives as fast as the
# speed limit and the chance constraint allow. The paper's ablation.
defaults:
  - hybrid
  - _self_

nmpc:
  beta_sigma: 0.0
