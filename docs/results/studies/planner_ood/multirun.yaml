hydra:
  run:
    dir: outputs/study/${name}/${now:%Y-%m-%d_%H-%M-%S}
  sweep:
    dir: docs/results/studies/planner_ood
    subdir: ${hydra.job.num}
  launcher:
    _target_: hydra_plugins.hydra_joblib_launcher.joblib_launcher.JoblibLauncher
    n_jobs: 2
    backend: null
    prefer: processes
    require: null
    verbose: 0
    timeout: null
    pre_dispatch: 2*n_jobs
    batch_size: auto
    temp_folder: null
    max_nbytes: null
    mmap_mode: r
  sweeper:
    _target_: hydra._internal.core_plugins.basic_sweeper.BasicSweeper
    max_batch_size: null
    params:
      planner: hybrid,hybrid_no_uncertainty,badgr,sampling,pursuit
      planner_seed: 0,1
      vehicle.world: default,ood
  help:
    app_name: ${hydra.job.name}
    header: '${hydra.help.app_name} is powered by Hydra.

      '
    footer: 'Powered by Hydra (https://hydra.cc)

      Use --hydra-help to view Hydra specific help

      '
    template: '${hydra.help.header}

      == Configuration groups ==

      Compose your configuration from those groups (group=option)


      $APP_CONFIG_GROUPS


      == Config ==

      Override anything in the config (foo.bar=value)


      $CONFIG


      ${hydra.help.footer}

      '
  hydra_help:
    template: 'Hydra (${hydra.runtime.version})

      See https://hydra.cc for more info.


      == Flags ==

      $FLAGS_HELP


      == Configuration groups ==

      Compose your configuration from those groups (For example, append hydra/job_logging=disabled
      to command line)


      $HYDRA_CONFIG_GROUPS


      Use ''--cfg hydra'' to Show the Hydra config.

      '
    hydra_help: ???
  hydra_logging:
    version: 1
    formatters:
      simple:
        format: '[%(asctime)s][HYDRA] %(message)s'
    handlers:
      console:
        class: logging.StreamHandler
        formatter: simple
        stream: ext://sys.stdout
    root:
      level: INFO
      handlers:
      - console
    loggers:
      logging_example:
        level: DEBUG
    disable_existing_loggers: false
  job_logging:
    version: 1
    formatters:
      simple:
        format: '[%(asctime)s][%(name)s][%(levelname)s] - %(message)s'
    handlers:
      console:
        class: logging.StreamHandler
        formatter: simple
        stream: ext://sys.stdout
      file:
        class: logging.FileHandler
        formatter: simple
        filename: ${hydra.runtime.output_dir}/${hydra.job.name}.log
    root:
      level: INFO
      handlers:
      - console
      - file
    disable_existing_loggers: false
  env: {}
  mode: MULTIRUN
  searchpath: []
  callbacks:
    output_dir_check:
      _target_: tools.cli.OutputDirCheck
    study_report:
      _target_: tools.study.StudyReport
  output_subdir: .hydra
  overrides:
    hydra:
    - hydra/launcher=joblib
    - hydra.sweep.dir=docs/results/studies/planner_ood
    - hydra.launcher.n_jobs=2
    - hydra.mode=MULTIRUN
    task:
    - +experiment=planner
    - drive.worlds=40
    - vehicle.world=ood
  job:
    name: study
    chdir: null
    override_dirname: +experiment=planner,drive.worlds=40,vehicle.world=ood
    id: ???
    num: ???
    config_name: study
    env_set: {}
    env_copy: []
    config:
      override_dirname:
        kv_sep: '='
        item_sep: ','
        exclude_keys: []
  runtime:
    version: 1.3.8
    version_base: '1.3'
    cwd: .
    config_sources:
    - path: hydra.conf
      schema: pkg
      provider: hydra
    - path: conf
      schema: file
      provider: main
    - path: ''
      schema: structured
      provider: schema
    output_dir: ???
    choices:
      experiment: planner
      vehicle: sim
      planner: sampling
      model: transformer
      sim: default
      world: default
      hydra/env: default
      hydra/callbacks: null
      hydra/job_logging: default
      hydra/hydra_logging: default
      hydra/hydra_help: default
      hydra/help: default
      hydra/sweeper: basic
      hydra/launcher: joblib
      hydra/output: default
  verbose: false
world:
  name: default
  size_m: 80.0
  height_resolution_m: 0.25
  visual_resolution_m: 2.0
  surface_resolution_m: 0.2
  texture_px_per_m: 10
  max_slope_deg: 15.0
  hill_count: 7
  goal_distance_m:
  - 30.0
  - 60.0
  road:
    width_m:
    - 2.2
    - 3.2
    branches: 3
  surfaces:
    road:
      rolling: 0.3
      drag_quadratic: 0.0
      lateral_grip: 1.0
      roughness_m: 0.002
    grass:
      rolling: 1.2
      drag_quadratic: 0.05
      lateral_grip: 0.8
      roughness_m: 0.008
    mud:
      rolling: 3.0
      drag_quadratic: 0.2
      lateral_grip: 0.45
      roughness_m: 0.03
    wet_leaves:
      rolling: 1.0
      drag_quadratic: 0.05
      lateral_grip: 0.18
      roughness_m: 0.006
    waterhole:
      rolling: 2.0
      drag_quadratic: 1.2
      lateral_grip: 0.6
      roughness_m: 0.01
      depth_m: 0.22
  patches:
    mud:
      count: 9
      radius_m:
      - 1.8
      - 4.0
    wet_leaves:
      count: 9
      radius_m:
      - 1.8
      - 4.0
    waterhole:
      count: 6
      radius_m:
      - 1.4
      - 2.6
  obstacles:
    tree:
      count: 45
      trunk_radius_m:
      - 0.12
      - 0.3
      height_m:
      - 3.0
      - 7.0
    other_obstacle:
      count: 40
      kinds:
      - rock
      - log
      - fence
      - crate
    human:
      count: 10
      speed_mps:
      - 0.5
      - 1.5
      path_length_m:
      - 6.0
      - 16.0
      clearance_m: 0.5
      start_clearance_m: 4.0
  jumps:
    count: 10
    length_m:
    - 1.6
    - 2.4
    width_m:
    - 1.4
    - 2.0
    height_m:
    - 0.18
    - 0.3
  corridor_fraction: 0.7
  corridor_width_m: 14.0
  start_clear_radius_m: 3.0
  appearance:
    palette: temperate
    tree_shape: round
    rock_shape: boulder
    light_elevation_deg:
    - 35.0
    - 75.0
sim:
  physics_hz: 240
  solver_iterations: 30
  control_dt: 0.2
  max_episode_steps: 300
  car:
    cm1: 12.0
    cm2: 3.6
    neutral_throttle: 0.0
    drag_brake_decel: 4.0
    brake_decel: 5.0
    max_steer_rad: 0.55
    steer_rate_rad_s: 4.0
    wheel_friction: 1.0
  sensors:
    camera:
      width: 128
      height: 72
      fov_h_deg: 100.0
      height_m: 0.3
      forward_m: 0.3
      tilt_down_deg: 12.0
      far_m: 35.0
      noise_std: 2.0
    imu:
      accel_noise_std: 0.05
      gyro_noise_std: 0.005
    gps:
      origin:
        lat: 47.397742
        lon: 8.545594
        alt: 488.0
      noise_std_m: 0.3
      rate_hz: 5.0
    heading_noise_std_rad: 0.01
    wheel_speed_noise_std: 0.02
  labels:
    near_distance_m:
      tree: 1.0
      other_obstacle: 1.0
      human: 2.0
    near_bearing_deg: 60.0
    bumpy_threshold: 7.0
    airborne_fraction: 0.5
  goal_radius_m: 1.5
model:
  kind: transformer
  image_size:
  - 48
  - 80
  conv_channels:
  - 16
  - 32
  - 48
  - 64
  conv_depth: 0
  embed_dim: 32
  state_tokens: 4
  num_layers: 2
  num_heads: 2
  ff_dim: 64
  dropout: 0.0
  frames: 1
  frame_gap_steps: 1
  speed_input: false
  speed_scale: 3.0
  causal: true
  logvar_min: -6.0
  logvar_max: 3.0
planner:
  _target_: planner.planners.sampling.SamplingPlanner
  checkpoint: ${checkpoint}
  goal: ${goal}
  goal_latlon: ${goal_latlon}
  candidates: 64
  throttle: 0.5
  extra_throttles: []
  steer_noise: 0.25
  goal_weight: 1.0
  collision_weight: 4.0
  collision_over_steps: mean
  uncertainty_weight: 2.0
  event_costs: {}
  scored_steps: null
  goal_tolerance_m: 1.0
  slow_radius_m: 3.0
  image_slow_after_s: 0.5
  image_stop_after_s: 1.5
  seed: 0
  threads: 1
vehicle:
  _target_: vehicle_link.sim.SimVehicle
  world: ood
  world_seed: 0
  episode_seed: 0
  throttle_cap: 1.0
  sim_overrides: null
name: planner
stages:
- evaluate_drive
store: multirun/study_store
horizon: 10
seed: 0
strides:
- 1
- 2
- 3
planner_seed: 0
checkpoint: null
goal: null
goal_latlon: null
deadline_s: null
collect:
  episodes: 8
  seed: 0
  episodes_per_world: 4
  workers: 1
ood:
  episodes: 0
  world: ood
  seed: 1000
train:
  epochs: 1
  batch_size: 16
  samples_per_epoch: 256
  ensemble:
    size: 2
  split:
    by: episode
    val_fraction: 0.15
    test_fraction: 0.15
  num_workers: 0
  threads: 1
evaluate_model:
  split: test
  num_workers: 0
  threads: 1
drive:
  worlds: 40
  first_world: 0
progress: false
