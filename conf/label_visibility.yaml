# python -m tools.label_visibility data_dir=DIR
# For the step-0 obstacle labels of every window: was the obstacle in the camera's view at the window's start?
data_dir: ???
strides: [1, 2, 3]      # the training strides; step 0 is `stride` frames after the start

hydra:
  callbacks:
    output_dir_check:         # hydra.run.dir / hydra.sweep.dir that is a file: one line, exit 2
      _target_: tools.common.cli.OutputDirCheck
  run:
    dir: outputs/label_visibility/${now:%Y-%m-%d_%H-%M-%S}
