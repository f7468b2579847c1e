# python -m tools.bench suites=[sim,link,sitl,models] -- each suite reads its own sub-config below
suites: [sim]
sim:
  control_steps: 200
  collect_episodes: 8
  world: default
link:
  latency_samples: 200
  telemetry_rates_hz: [200, 1000]
  duration_s: 5
  command_hz: 20
sitl: {}
models:
  data_dir: null      # a tools.collect output adds the end-to-end training-throughput row
  rounds: 3
  threads: 2
