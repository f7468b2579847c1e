# python -m tools.identify data_dir=DIR [episodes=N] [seed=S] [per_surface=[Cr0,Cr2]] [segment_steps=5]
# Fits planner/control/dynamics.py's parameters to collected episodes; writes dynamics.yaml, fit.json, fit.md, fit.png.
data_dir: null
episodes: null            # seeded random subset of this many episodes (null = all)
seed: 0                   # subset and fit/check split
check_fraction: 0.25      # episodes held out: every metric is measured on them
segment_steps: 5          # open-loop steps of a fitted segment (5 = 1 s at 0.2-s rows)
surfaces: [road, grass, mud, wet_leaves, waterhole]   # surfaces that get their own values of ...
per_surface: [Cr0, Cr2, Cm1, C2]                      # ... these parameters ([] = one global set only)
horizons_s: [1.0, 3.0]    # open-loop horizons of the metrics
residual_scale:           # a residual of this size weighs 1 in the cost
  speed_mps: 0.1
  position_m: 0.1
  yaw_rad: 0.05
loss: soft_l1             # linear | soft_l1 | huber | cauchy (scipy least_squares)
max_nfev: 100             # solver evaluations per stage (one set; joint with per-surface values; surface-blind global)
plot_segments: 4          # held-out speed traces drawn in fit.png
progress: true

hydra:
  callbacks:
    output_dir_check:         # hydra.run.dir / hydra.sweep.dir that is a file: one line, exit 2
      _target_: tools.common.cli.OutputDirCheck
  run:
    dir: outputs/identify/${now:%Y-%m-%d_%H-%M-%S}
