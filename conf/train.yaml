# python -m tools.train data_dir=DIR model=transformer horizon=20 ensemble.size=5 epochs=E
# Rerunning the same command resumes from the run dir's last checkpoint.
defaults:
  - model: transformer
  - _self_

data_dir: ???             # a dataset dir, or a list [DIR1,DIR2] (sim collections and recorded runs, pooled)
data_weights: null        # per data_dir, e.g. [1,4]: a window's relative chance to be drawn (null: all alike)
resize_images: false      # allow data dirs of different image sizes (fields of view must agree always)
init: null                # checkpoint to fine-tune from (same model config, ensemble size, horizon)
init_normalization: checkpoint  # with init: keep the checkpoint's normalisation, or `data` to recompute it
horizon: 20
seed: 0
epochs: 10
batch_size: 32
samples_per_epoch: null   # null = one pass over all training windows
strides: [1, 2, 3]        # 0.2 / 0.4 / 0.6 s steps, drawn per sample
label_rule: stride_priority  # a stride's event: the sim's priority over all its frames (or last_frame)
ensemble:
  size: 5
  bootstrap: true         # each member weights samples by its own bootstrap resample of episodes
split:
  by: episode             # or world_seed
  val_fraction: 0.15
  test_fraction: 0.15
  seed: 0
augment:
  flip: true              # mirrors image, steering, lateral displacement
  jitter: 0.2             # brightness / contrast / saturation
optim:
  lr: 1.0e-3
  weight_decay: 1.0e-4
  grad_clip: 10.0         # per member
class_weighting: sqrt_inverse   # none | inverse | sqrt_inverse
loss:
  event: 1.0
  collision: 1.0
  bumpy: 0.5
  displacement: 0.5
  nll_beta: 0.5           # beta-NLL: keeps the variance term from dominating the shared trunk
num_workers: 1            # DataLoader worker processes (each opens the HDF5 files itself)
threads: null             # torch threads; null = cores left after the workers (1 on 2 cores)
device: auto              # auto (a GPU when torch sees one) | cpu | cuda | cuda:N; checkpoints are saved on the CPU
progress: true
run_name: ${model.kind}_h${horizon}_m${ensemble.size}_s${seed}

hydra:
  callbacks:
    output_dir_check:         # hydra.run.dir / hydra.sweep.dir that is a file: one line, exit 2
      _target_: tools.common.cli.OutputDirCheck
  run:
    dir: outputs/train/${run_name}
  sweep:
    dir: multirun/train
    subdir: ${run_name}
