# python -m tools.collect out_dir=DIR episodes=N workers=W seed=S world=default [shard=i shards=K]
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
shard: 0                     # this job's part of a collection in `shards` jobs: the episodes with
shards: 1                    # index % shards == shard, written to out_dir/part_<shard>/ (1: out_dir itself)
exploration:
  target_weights:            # how often each kind of target is drawn (1 for kinds not named):
    human: 2.0               # obstacle, human, ramp, mud, wet_leaves, waterhole, road, goal
preview: false
preview_frames: 48
progress: true

hydra:
  callbacks:
    output_dir_check:         # hydra.run.dir / hydra.sweep.dir that is a file: one line, exit 2
      _target_: tools.common.cli.OutputDirCheck
