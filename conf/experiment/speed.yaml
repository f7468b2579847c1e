# @package _global_
# Training data at a fixed 1x, 2x or 3x speed (stride of 0.2 / 0.4 / 0.6 s per step) against a stride drawn
# per sample: each model scored on its own strides, per step, with its uncertainty.
#   python -m tools.study -m +experiment=speed hydra/launcher=joblib
# Full size: add collect.episodes=1040 ood.episodes=24 train.epochs=6 train.ensemble.size=5
#   train.samples_per_epoch=null seed=0,1,2 (as in conf/experiment/model.yaml).
name: speed
stages: [collect, train, evaluate_model]
ood:
  episodes: 4
hydra:
  sweeper:
    params:
      strides: "[1],[2],[3],[1,2,3]"
