# @package _global_
# Does the transformer beat the LSTM, and at which horizon? Both kinds at horizons 10/20/40 on one shared
# collection, scored per prediction step on the held-out episodes and on ood worlds.
#   python -m tools.study -m +experiment=model hydra/launcher=joblib
# Full size (the recipe of the README's data and training section; seeds as replicates):
#   python -m tools.study -m +experiment=model hydra/launcher=cluster collect.episodes=1040 ood.episodes=24 \
#     train.epochs=6 train.ensemble.size=5 train.samples_per_epoch=null train.split.by=world_seed \
#     train.split.val_fraction=0.1 train.split.test_fraction=0.05 seed=0,1,2
name: model
stages: [collect, train, evaluate_model]
ood:
  episodes: 4
hydra:
  sweeper:
    params:
      model: transformer,lstm
      horizon: 10,20,40
