checkpoint: null
checkpoints:
- outputs/train/transformer_h10_m5_s0/ensemble.pt
- outputs/train/lstm_h10_m5_s0/ensemble.pt
- outputs/train/transformer_h20_m5_s0/ensemble.pt
- outputs/train/lstm_h20_m5_s0/ensemble.pt
- outputs/train/transformer_h40_m5_s0/ensemble.pt
- outputs/train/lstm_h40_m5_s0/ensemble.pt
data_dir: data/synth20k
split: test
ood_dir: data/ood_test
seed: 0
batch_size: 64
num_workers: 1
threads: null
