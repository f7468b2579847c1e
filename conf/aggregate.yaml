# python -m tools.aggregate dir=DIR [out=DIR] [reference=SETTING] [pairs=[SETTING:REFERENCE,...]]
dir: null           # a multirun dir (or any dir holding Hydra job dirs)
out: null           # where the tables and figures go (null: dir itself)
reference: null     # the setting every other is compared with, paired by world and seed (null: the one the
                    # experiment names, e.g. sampling for planner); a name with '=' is quoted: reference='planner.throttle=0.3'
pairs: null         # also compare SETTING with its own REFERENCE, e.g. [hybrid:hybrid_no_uncertainty] (null: the experiment's)

hydra:
  callbacks:
    output_dir_check:         # hydra.run.dir / hydra.sweep.dir that is a file: one line, exit 2
      _target_: tools.common.cli.OutputDirCheck
