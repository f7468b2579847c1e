# python -m tools.bench suites=[sim,link,sitl,models,planning,sweep,record] -- each suite reads its own sub-config below
suites: [sim]
repeats: 3            # runs of each suite: a row reports the median and the min
busy_cores: 0.25      # warn when other processes used more CPU than this (in cores) during a run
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
planning:             # one hybrid tick and its stages on real sim observations (tools/bench_suites/planning.py)
  world_seed: 0
  ticks: 60           # observations of a pursuit drive; the first warmup_ticks (MHE window filling) are not timed
  warmup_ticks: 12
  horizons: [10, 20]  # H20: the shipped weights, position table extended (steps 11-20 reuse step 10's)
  populations: [32, 64]
  threads: 1
sweep:                # a joblib multirun of trivial jobs against their own work (tools/bench_suites/sweep.py)
  jobs: 4
  n_jobs: 2
  work_s: 2.0         # each job's pure-Python loop
record:               # a sim-vehicle tick at 128x72 with and without record=true's journal write (tools/bench_suites/record.py)
  ticks: 100

hydra:
  callbacks:
    output_dir_check:         # hydra.run.dir / hydra.sweep.dir that is a file: one line, exit 2
      _target_: tools.common.cli.OutputDirCheck
