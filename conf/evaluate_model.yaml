# python -m tools.evaluate_model checkpoint=FILE data_dir=DIR [ood_dir=DIR] [checkpoints=[A,B,...]] [calibrate=true]
checkpoint: null      # one checkpoint file ...
checkpoints: []       # ... or several (one line per model in every figure)
data_dir: ???
split: test           # test | val | train (need the training data) | all
episode_every: 1      # score every k-th episode of the split (e.g. 15 with split=train: a quick look at the fit)
ood_dir: null         # a collection from world=ood: mean uncertainty on both + separation AUROC
seed: 0              # draws each window's stride (1, 2, 3): the same samples for every model
calibrate: false      # first fit each checkpoint's calibration (docs/models.md, Calibration) and evaluate the result
calibration_dir: null # data the calibration is fitted on (null: data_dir); may hold only some parts of a collection
calibration_split: val  # val: the checkpoint's validation episodes (all must be there) | all: a held-out collection
calibrated_checkpoint: null  # where the calibrated checkpoint goes (null: <output dir>/<checkpoint file name>)
batch_size: 64
num_workers: 1
threads: null         # torch threads; null = cores left after the workers

hydra:
  callbacks:
    output_dir_check:         # hydra.run.dir / hydra.sweep.dir that is a file: one line, exit 2
      _target_: tools.common.cli.OutputDirCheck
  run:
    dir: outputs/evaluate_model/${now:%Y-%m-%d_%H-%M-%S}
