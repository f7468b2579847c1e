# A real ArduPilot Rover (or anything speaking MAVLink like it). Nothing arms unless arm=true.
_target_: vehicle_link.mavlink.MavlinkVehicle
link:                         # the connection (vehicle_link/connection.py)
  url: udpin:0.0.0.0:14550    # udpin/udpout/tcp/tcpin HOST:PORT, or a serial device: /dev/ttyUSB0 (baud below)
  baud: 57600                 # serial only: SiK radios 57600, USB 115200
  gcs_sysid: 255              # must equal the vehicle's MAV_GCS_SYSID (SYSID_MYGCS before 4.7), or RC overrides are ignored
  vehicle_sysid: 1            # MAV_SYSID (SYSID_THISMAV before 4.7); null = first autopilot heard
  vehicle_compid: 1
  connect_timeout_s: 10.0
  ack_timeout_s: 1.0
  signing_key_file: null      # MAVLink2 signing key file (outside the repo), or
  signing_key_env: null       # the name of an environment variable holding the key
telemetry_rates_hz:           # MAV_CMD_SET_MESSAGE_INTERVAL requests
  HEARTBEAT: 4.0
  GLOBAL_POSITION_INT: 10.0
  ATTITUDE: 20.0
  SCALED_IMU: 20.0
  VFR_HUD: 5.0
  SYS_STATUS: 1.0
  GPS_RAW_INT: 2.0
mode: MANUAL                  # Rover mode set at start (by number: MANUAL 0, HOLD 4, GUIDED 15)
arm: false                    # arm only when explicitly asked: vehicle.arm=true
arming:
  timeout_s: 20.0             # give up arming after this long when the vehicle refuses for a lasting reason
  settle_timeout_s: 90.0      # ... or after this long while it reports only checks that clear by themselves (EKF, GPS, sensors settling)
  retry_s: 1.0
rc:                           # RC override channels
  read_params: true           # read RCn_MIN/TRIM/MAX/REVERSED/DZ, RCMAP_*, MAV_GCS_SYSID / SYSID_MYGCS, RC_OVERRIDE_TIME, FS_* at connect
  param_timeout_s: 3.0
  # min/trim/max/reversed/dz are replaced by the vehicle's RCn_* when it answers PARAM_REQUEST_READ
  # (these are ArduPilot Rover's defaults, the fallback for a vehicle that does not answer)
  steer: {channel: 1, min: 1100, trim: 1500, max: 1900, reversed: false, dz: 30}
  throttle: {channel: 3, min: 1100, trim: 1500, max: 1900, reversed: false, dz: 30}  # throttle 0 -> trim
  stream_hz: 20.0             # RC_CHANNELS_OVERRIDE keep-alive (>= 15; never below 10 Hz; RC_OVERRIDE_TIME default 3 s)
watchdog:                     # what sends neutral (vehicle_link/watchdog.py)
  heartbeat_timeout_s: 1.0    # heartbeat loss -> neutral (HEARTBEAT requested at 4 Hz above)
  planner_deadline_s: 0.5     # no planner command for this long -> neutral
  resume_healthy_s: 2.0       # after link loss: healthy this long before resume is allowed
  failsafe_hold: false        # also switch to HOLD on any watchdog trip and on stop
throttle_cap: 0.5             # max throttle sent, whatever the planner asks
geofence_radius_m: 50.0       # farther than this from the origin -> neutral, latched
origin: null                  # {lat, lon, alt} of local ENU (0, 0); null = the world's origin (world_url), else the first GPS fix
world_url: null               # a simulator's mission (goal, origin): the observation's goal when goal is unset
home_tolerance_m: 5.0         # with world_url: the vehicle's first fix must be this close to the simulated car
require_fix: true
fix_timeout_s: 15.0
tlog: ${hydra:runtime.output_dir}/vehicle.tlog
camera: null                  # OpenCV source: device index (0), file, or stream URL
image_width: 160
image_height: 120
camera_fov_h_deg: null        # the camera's horizontal field of view (deg), recorded with record=true; null = unknown
camera_calibration: null      # OpenCV calibration file (camera_matrix, distortion_coefficients; YAML or JSON), or null
bumper_channel: null          # RC input channel (1-18) wired to a bumper switch, read from RC_CHANNELS; null = no switch
bumper_pwm: 1700              # the switch reads closed above this PWM (us)
