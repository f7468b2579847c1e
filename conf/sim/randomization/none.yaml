# No domain randomisation: the sim renders exactly as configured. The ranges are default's, so
# `sim.randomization.factors=[blur]` switches one factor on with them.
defaults:
  - default
  - _self_
factors: []
