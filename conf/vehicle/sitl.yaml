# ArduPilot SITL (ardurover --model JSON) with the PyBullet racecar as its physics: mavlink + the bridge's camera.
defaults:
  - mavlink
  - _self_

url: tcp:127.0.0.1:5760                    # SITL's SERIAL0; or udpin:0.0.0.0:14550 behind MAVProxy
camera: http://127.0.0.1:8080/camera.mjpg  # MJPEG stream served by the JSON bridge
origin: {lat: 47.397742, lon: 8.545594, alt: 488.0}  # sim origin; start SITL with the same --home
