# python -m tools.drive vehicle=sim|mavlink|sitl planner=hybrid|sampling|pursuit goal=[x,y] duration_s=60
# The defaults drive the sim car with the shipped model (planner=hybrid, models/transformer_h10.pt).
# Logs (drive.jsonl, summary.json, vehicle.tlog for MAVLink) go to Hydra's output dir.
defaults:
  - vehicle: sim
  - planner: hybrid
  - _self_

checkpoint: models/transformer_h10.pt  # model of learned planners (pursuit ignores it); see README
deadline_s: 0.15          # planning deadline of one tick; over it the hybrid planner sends the safe command
goal: null                  # [x, y] local ENU metres; null = the vehicle's goal (sim) or goal_latlon
goal_latlon: null           # [lat, lon] degrees, converted with the vehicle's own GPS fix
duration_s: 60.0            # time limit of the run: simulated time on vehicle=sim, wall-clock time otherwise
rate_hz: 5.0                # control loop rate (the sim's control period is 0.2 s)
pace: true                  # hold the loop to rate_hz; pace=false runs the lockstep sim flat out
print_every_s: 1.0          # status line period; 0 = none
stop_at_goal: true          # end the run when the planner reports status at_goal
resume_after_link_loss: false  # true: after a link loss, ask to resume once the link is healthy again
record: false               # true: write the run as a dataset (docs/dataset.md "Recorded runs"): frames, commands, telemetry
record_dir: null            # folder of the recorded dataset; null = dataset/ in the run's output dir. Runs append shards
viz: none                   # rerun: record a live view (camera, candidate paths, predictions, command) to drive.rrd; needs pip install -e ".[viz]"
video: false                # true: drive.mp4 (camera image, chosen and candidate paths, speed, command, risk, uncertainty per tick) and drive_plan.png (its riskiest tick)

hydra:
  callbacks:
    output_dir_check:         # hydra.run.dir / hydra.sweep.dir that is a file: one line, exit 2
      _target_: tools.common.cli.OutputDirCheck
