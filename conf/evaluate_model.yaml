# python -m tools.evaluate_model checkpoint=FILE data_dir=DIR [ood_dir=DIR] [checkpoints=[A,B,...]]
checkpoint: null      # one checkpoint file ...
checkpoints: []       # ... or several (one line per model in every figure)
data_dir: ???
split: test           # test | val | train (need the training data) | all
ood_dir: null         # a collection from world=ood: mean uncertainty on both + separation AUROC
batch_size: 64
num_workers: 2
threads: 2

hydra:
  run:
    dir: outputs/evaluate_model/${now:%Y-%m-%d_%H-%M-%S}
