# python -m tools.evaluate_drive worlds=10 first_world=0 [planner=pursuit] [checkpoint=FILE]
# Closed-loop evaluation on the sim: one tools.drive run per world seed, scored and plotted.
# Rerunning the same command into the same run dir skips the worlds already driven.
defaults:
  - vehicle: sim
  - planner: sampling
  - _self_

checkpoint: models/transformer_h10.pt  # model of learned planners (pursuit ignores it)
deadline_s: null          # no planning deadline: lockstep results must not depend on the machine
goal: null                  # null: each world's own goal
goal_latlon: null
first_world: 0              # world seeds first_world .. first_world + worlds - 1
worlds: 10
duration_s: 600.0           # simulated-time limit per run; the sim episode ends itself first (max_episode_steps)
rate_hz: 5.0
pace: false                 # lockstep sim: run flat out, the result is the same
print_every_s: 0            # no per-tick lines; the progress bar shows the worlds
stop_at_goal: true
resume_after_link_loss: false
viz: none                   # rerun: record a live view (camera, candidate paths, predictions, command) to drive.rrd; needs pip install -e ".[viz]"
progress: true
compare_to: null            # another evaluation's closed_loop.json: per-world pairs, McNemar, paired bootstrap
score:                      # the return every run is scored by (tools/driving/metrics.py), the same for every planner
  position_weight: 1.0      # BADGR's a_pos: angle between the car's motion and the goal direction / pi
  bumpiness_weight: 0.5     # BADGR's a_bum: per bumpy step

hydra:
  callbacks:
    output_dir_check:         # hydra.run.dir / hydra.sweep.dir that is a file: one line, exit 2
      _target_: tools.common.cli.OutputDirCheck
    sweep_summary:          # after -m: sweep.json / sweep.md rank the runs of the sweep
      _target_: tools.driving.report.SweepSummary
  run:
    dir: outputs/evaluate_drive/${now:%Y-%m-%d_%H-%M-%S}
  sweep:                    # -m planner.collision_weight=4,8 ...: one evaluation per combination
    dir: multirun/evaluate_drive/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.job.override_dirname}
