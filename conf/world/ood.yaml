# Out-of-distribution world: same rules and physics, appearance never used by `default`.
defaults:
  - default
  - _self_
name: ood
appearance:
  palette: arid
  tree_shape: conifer
  rock_shape: slab
  light_elevation_deg: [15.0, 35.0]
