checkpoint: null
checkpoints:
- outputs/v3/transformer_h10_4x/ensemble.pt
- outputs/v3/lstm_h10_4x/ensemble.pt
data_dir: data/v2/heldout120
split: all
ood_dir: data/v2/ood_test
seed: 0
batch_size: 64
num_workers: 1
threads: null
