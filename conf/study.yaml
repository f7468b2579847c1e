# python -m tools.study -m +experiment=model|speed|planner|sensitivity [hydra/launcher=joblib|submitit_local|cluster] [overrides]
# One Hydra job per sweep point; each job runs `stages` in order and writes metrics.json into its job dir:
#   collect        tools.collect into <store>/data/<key>: keyed by the collection settings, shared by every job
#   train          tools.train into <store>/train/<key>: keyed by the training settings (a finished run is reused)
#   evaluate_model tools.evaluate_model of the trained checkpoint on its held-out test episodes (and ood data)
#   evaluate_drive tools.evaluate_drive: closed loop on drive.worlds sim worlds with `planner`
# A stage whose output exists complete is reused (the job log says so). Every seed comes from this config,
# so rerunning a job reproduces it. The multirun ends by writing aggregate.md (python -m tools.aggregate dir=DIR).
defaults:
  - world: default          # the collection's world
  - sim: default            # the collection's sim (camera, labels, episode length)
  - model: transformer      # tools.train's model
  - planner: sampling       # tools.evaluate_drive's planner
  - vehicle: sim            # tools.evaluate_drive's vehicle (vehicle.world=ood drives the ood worlds)
  - _self_

name: custom                # the study's name: its multirun dir is multirun/study/<name>/<time>
stages: [collect, train, evaluate_model]
store: multirun/study_store # collections and trained runs, keyed by their settings (a shared folder on a cluster)

horizon: 10                 # tools.train's horizon, seed and strides
seed: 0
strides: [1, 2, 3]
planner_seed: 0             # planner.seed of the planners that have one (sampling, hybrid, badgr)
checkpoint: null            # the model every learned planner drives; null: each planner's own (badgr: the LSTM); the trained one when `train` runs
goal: null                  # as tools.evaluate_drive: null = each world's own goal
goal_latlon: null
deadline_s: null            # no planning deadline: lockstep results do not depend on the machine

collect:                    # tools.collect's keys (conf/collect.yaml's defaults for the others)
  episodes: 8
  seed: 0
  episodes_per_world: 4
  workers: 1                # the jobs already run in parallel
ood:                        # a second collection on another world for evaluate_model's OOD check
  episodes: 0               # 0: none
  world: ood
  seed: 1000
train:                      # tools.train's keys besides model, horizon, seed and strides (conf/train.yaml for the others)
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
evaluate_model:             # tools.evaluate_model's keys (conf/evaluate_model.yaml for the others)
  split: test
  num_workers: 0
  threads: 1
drive:                      # tools.evaluate_drive's keys (conf/evaluate_drive.yaml for the others)
  worlds: 2
  first_world: 0
progress: false

hydra:
  callbacks:
    output_dir_check:
      _target_: tools.common.cli.OutputDirCheck
    study_report:             # after -m: aggregate.csv / aggregate.md in the sweep dir, failed jobs named
      _target_: tools.studies.job.StudyReport
  run:
    dir: outputs/study/${name}/${now:%Y-%m-%d_%H-%M-%S}
  sweep:
    dir: multirun/study/${name}/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.job.num}     # a job's overrides: <job dir>/.hydra/overrides.yaml
