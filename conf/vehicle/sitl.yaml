# ArduPilot SITL (ardurover --model JSON) with the PyBullet racecar as its physics (python -m sim.ardupilot_json):
# vehicle=mavlink plus the bridge's camera stream.
defaults:
  - mavlink
  - _self_

url: tcp:127.0.0.1:5760                     # SITL's SERIAL0; or udpin:0.0.0.0:14550 behind MAVProxy
camera: http://127.0.0.1:8090/stream.mjpg   # MJPEG stream served by sim.ardupilot_json (--camera-port 8090)
image_width: 128                            # the sim camera's size (conf/sim/default.yaml sensors.camera)
image_height: 72
origin: {lat: 47.397742, lon: 8.545594, alt: 488.0}  # the sim's GPS origin; start SITL with the same --home
