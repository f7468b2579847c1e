# Procedural offroad world (sim/layout.py, sim/terrain.py, sim/appearance.py read these keys).
name: default
size_m: 80.0                 # square map side, centred on the origin
height_resolution_m: 0.25    # collision heightfield cell (fine enough for roughness to be felt)
visual_resolution_m: 2.0     # rendered terrain mesh cell (rendering cost scales with its triangles)
surface_resolution_m: 0.2   # surface map cell (labels, physics, texture)
texture_px_per_m: 10
max_slope_deg: 15.0
hill_count: 7
goal_distance_m: [30.0, 60.0]
road:
  width_m: [2.2, 3.2]
  branches: 3
surfaces:                    # physics per surface: rolling resistance (m/s^2 + per speed^2),
                             # lateral grip multiplier, extra drag, roughness amplitude (m)
  road:       {rolling: 0.3, drag_quadratic: 0.0, lateral_grip: 1.0,  roughness_m: 0.002}
  grass:      {rolling: 1.2, drag_quadratic: 0.05, lateral_grip: 0.8, roughness_m: 0.008}
  mud:        {rolling: 3.0, drag_quadratic: 0.2, lateral_grip: 0.45, roughness_m: 0.03}
  wet_leaves: {rolling: 1.0, drag_quadratic: 0.05, lateral_grip: 0.18, roughness_m: 0.006}
  waterhole:  {rolling: 2.0, drag_quadratic: 1.2, lateral_grip: 0.6,  roughness_m: 0.01, depth_m: 0.22}
patches:                     # count and radius range of each patch surface
  mud:        {count: 9, radius_m: [1.8, 4.0]}
  wet_leaves: {count: 9, radius_m: [1.8, 4.0]}
  waterhole:  {count: 6, radius_m: [1.4, 2.6]}
obstacles:
  tree:           {count: 45, trunk_radius_m: [0.12, 0.3], height_m: [3.0, 7.0]}
  other_obstacle: {count: 40, kinds: [rock, log, fence, crate]}
  human:          {count: 10, speed_mps: [0.5, 1.5], path_length_m: [6.0, 16.0],
                   clearance_m: 0.5,          # walking line to the surface of any tree, rock or mound
                   start_clearance_m: 4.0}    # walking line beyond start_clear_radius_m from the start
walker_reaction:             # a person who sees the car coming stops walking until it has passed
  enabled: false             # off: people walk blind to the car (the harder test)
  distance_m: 3.0            # the car within this of the person...
  closing_mps: 0.2           # ...and approaching them at least this fast
  view_deg: 180.0            # ...inside this field of view around their walking direction
  clear_m: 1.5               # they walk on once the car no longer approaches and is this far
jumps:
  count: 10
  length_m: [1.6, 2.4]
  width_m: [1.4, 2.0]
  height_m: [0.18, 0.3]
corridor_fraction: 0.7       # share of features placed near the start-goal corridor
corridor_width_m: 14.0
start_clear_radius_m: 3.0
appearance:
  palette: temperate         # sim/appearance.py PALETTES key (or a list: one drawn per world)
  tree_shape: round          # round | conifer | columnar | broad (or a list: one drawn per world)
  rock_shape: boulder        # boulder | slab | angular | cluster (or a list: one drawn per world)
  light_elevation_deg: [35.0, 75.0]
