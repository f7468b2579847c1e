# Training world of varied looks: every world seed draws its own palette, tree shape and rock shape
# (sim/appearance.py world_look) from these lists, and its light from a wider elevation range. Never
# the looks of `world=ood` (palette arid, conifer trees, slab rocks), which stay the test.
defaults:
  - default
  - _self_
name: varied
appearance:
  palette: [temperate, autumn, alpine, spring]
  tree_shape: [round, columnar, broad]
  rock_shape: [boulder, angular, cluster]
  light_elevation_deg: [25.0, 85.0]
