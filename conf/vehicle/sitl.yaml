# ArduPilot SITL (ardurover --model JSON) with the PyBullet racecar as its physics (python -m sim.ardupilot_json):
# vehicle=mavlink plus the bridge's camera stream and world. The RC mapping is read from SITL at connect.
defaults:
  - mavlink
  - _self_

link:
  url: tcp:127.0.0.1:5760                   # SITL's SERIAL0; or udpin:0.0.0.0:14550 behind MAVProxy
camera: http://127.0.0.1:8090/stream.mjpg   # MJPEG stream served by sim.ardupilot_json (--camera-port 8090)
world_url: http://127.0.0.1:8090/world.json # the bridge's goal and GPS origin: no goal=[x,y] needed
image_width: 128                            # the sim camera's size (conf/sim/default.yaml sensors.camera)
image_height: 72
camera_fov_h_deg: 100.0                     # the sim camera's horizontal field of view (sensors.camera.fov_h_deg)
origin: null                                # taken from world_url (the sim's GPS origin; SITL's --home must be it)
throttle_cap: 1.0                           # a simulated car: the planner's full throttle range
rc:  # fallback mapping (rover.parm's RC1/RC3 1000..2000, Rover's deadzone 30) if SITL does not answer parameter reads
  steer: {channel: 1, min: 1000, trim: 1500, max: 2000, reversed: false, dz: 30}
  throttle: {channel: 3, min: 1000, trim: 1500, max: 2000, reversed: false, dz: 30}
geofence_radius_m: 60.0                     # the 80 m x 80 m world's corners are 57 m from its origin
