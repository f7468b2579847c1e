# python -m tools.label data_dir=DIR labels=FILE [default_class=NAME]
# Imports time-interval event labels (CSV start,end,class[,episode]) into a recorded dataset.
data_dir: ???
labels: ???              # CSV: start,end,class (s since the run start); 4th column episode when DIR holds several runs
default_class: null      # class of rows outside every interval (null: -1, no label)
sheet_frames: 24         # frames on each run's contact sheet, DIR/labels/episode_NNNNNN.png
sheet_columns: 6

hydra:
  callbacks:
    output_dir_check:         # hydra.run.dir / hydra.sweep.dir that is a file: one line, exit 2
      _target_: tools.common.cli.OutputDirCheck
  run:
    dir: outputs/label/${now:%Y-%m-%d_%H-%M-%S}
