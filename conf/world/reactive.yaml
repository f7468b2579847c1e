# The default worlds with people who see the car coming and wait for it (sim/world.py WalkerReaction):
# the same layouts seed for seed, so planners compare paired with the blind walkers of `default`.
defaults:
  - default
  - _self_
name: reactive
walker_reaction:
  enabled: true
