# python -m tools.collect out_dir=DIR episodes=N workers=W seed=S world=default
defaults:
  - world: default
  - sim: default
  - _self_
out_dir: null
episodes: 40
workers: 2
seed: 0
episodes_per_world: 4        # consecutive episodes share a world (new start pose and goal)
overwrite: false
preview: false
preview_frames: 48
progress: true
