# python -m tools.report [dirs=[DIR,...]] [out=FILE] [reference=SETTING] [pairs=[SETTING:REFERENCE,...]]
dirs: []                          # multirun dirs (of tools.study, or any dir tools.aggregate reads);
                                  # empty: every study under multirun/study/<name>/<time>/
out: multirun/study/report.html   # the page to write
reference: null                   # the setting every other is compared with, paired by world and seed (null: the
                                  # experiment's); a name with '=' is quoted: reference='planner.throttle=0.3'
pairs: null                       # also compare SETTING with its own REFERENCE, e.g. [hybrid:hybrid_no_uncertainty]

hydra:
  callbacks:
    output_dir_check:         # hydra.run.dir / hydra.sweep.dir that is a file: one line, exit 2
      _target_: tools.common.cli.OutputDirCheck
