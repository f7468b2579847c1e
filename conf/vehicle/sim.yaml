# The PyBullet racecar in-process (lockstep: one command = one 0.2 s control period).
_target_: vehicle_link.sim.SimVehicle
world: default
world_seed: 0
episode_seed: 0
throttle_cap: 1.0
sim_overrides: null           # nested overrides of conf/sim/default.yaml, e.g. {max_episode_steps: 600}
bumper: false                 # true: the chassis touching an obstacle is a bumper switch (extras.bumper; recorded, labelled as collision), and contact does not end the episode
