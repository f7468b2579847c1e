# python -m tools.recording record_dir=DIR: finalise the journals a killed recording left in DIR, rewrite its manifest
record_dir: null    # the folder a recording (tools.drive ... record=true record_dir=DIR) wrote

hydra:
  callbacks:
    output_dir_check:         # hydra.run.dir / hydra.sweep.dir that is a file: one line, exit 2
      _target_: tools.common.cli.OutputDirCheck
