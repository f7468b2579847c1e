# python -m tools.bench suites=[sim]   -- each suite reads its own sub-config below
suites: [sim]
sim:
  control_steps: 200
  collect_episodes: 8
  world: default
