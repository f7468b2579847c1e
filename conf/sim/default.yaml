# Racecar, sensors, labels and rates (sim/racecar.py, sim/sensors.py, sim/labels.py).
defaults:
  - randomization: none       # sim/randomization=default: domain randomisation of the camera's view (docs/camera.md)
  - _self_
physics_hz: 240
solver_iterations: 30         # Bullet's contact solver; at 10 a braked car creeps down a 12-degree slope at 1 cm/s
control_dt: 0.2              # s; data and control at 5 Hz
max_episode_steps: 300
car:
  # motor force per mass (Cm1 - Cm2 V) D, the structure of the paper's vehicle model;
  # tuned so that full throttle on flat road settles near 3 m/s
  cm1: 12.0
  cm2: 3.6
  # ESC at neutral: |throttle| at or below neutral_throttle holds the wheels with a torque worth
  # drag_brake_decel (m/s^2; 15-degree slopes need 2.5). A negative throttle brakes (up to
  # brake_decel more) while the car rolls forward faster than reverse_below_speed (m/s), and
  # below that drives backwards with reverse_fraction of the forward force and top speed (forward/brake/reverse ESC)
  neutral_throttle: 0.0
  drag_brake_decel: 4.0
  brake_decel: 5.0
  reverse_below_speed: 0.15
  reverse_fraction: 0.5
  max_steer_rad: 0.55
  steer_rate_rad_s: 4.0
  wheel_friction: 1.0
sensors:
  camera:
    width: 128
    height: 72
    fov_h_deg: 100.0
    height_m: 0.3            # above the ground contact plane
    forward_m: 0.3            # ahead of the base origin (the front axle is at 0.325)
    tilt_down_deg: 12.0
    far_m: 35.0
    noise_std: 2.0           # uint8 levels of Gaussian pixel noise
    calibration: null        # an OpenCV calibration file: its size, intrinsics and distortion replace width, height, fov_h_deg (docs/camera.md)
  imu:
    accel_noise_std: 0.05    # m/s^2
    gyro_noise_std: 0.005    # rad/s
  gps:
    origin: {lat: 47.397742, lon: 8.545594, alt: 488.0}
    noise_std_m: 0.3
    rate_hz: 5.0
  heading_noise_std_rad: 0.01
  wheel_speed_noise_std: 0.02
labels:
  near_distance_m:           # obstacle class when this close to the car's footprint (or one number) ...
    tree: 1.0
    other_obstacle: 1.0
    human: 2.0               # a person gets a wider berth: their event is predicted earlier
  near_bearing_deg: 60.0     # ... and ahead of it: closest point within this bearing of the heading
  bumpy_threshold: 7.0       # m/s^2 RMS vertical acceleration over a step (flat-road floor is about 4)
  airborne_fraction: 0.5     # share of physics steps without ground contact that means "jump"
goal_radius_m: 1.5
