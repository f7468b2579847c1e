# Domain randomisation of the camera's view, drawn per episode from the episode seed (sim/randomization.py).
# `factors` lists what is drawn; every [low, high] range is drawn uniformly once per episode.
factors: [appearance, light, exposure, white_balance, blur, noise, jpeg]
appearance:
  colour_scale: [0.75, 1.25]   # every object's RGB times one factor (the ground texture is drawn anew from the palette)
  colour_jitter: 0.08          # ... and times (1 + N(0, this)) per channel
light:
  elevation_deg: [20.0, 85.0]  # light direction above the horizon (the worlds draw 35-75)
  azimuth_deg: [-180.0, 180.0]
  diffuse: [0.15, 0.6]         # TinyRenderer's lightDiffuseCoeff (its default: 0.35)
  ambient: [0.4, 0.8]          # TinyRenderer's lightAmbientCoeff (its default: 0.6)
exposure:
  gain: [0.6, 1.5]             # every pixel times this
white_balance:
  gain: [0.85, 1.15]           # each colour channel times its own draw
blur:
  sigma_px: [0.0, 1.5]         # Gaussian blur sigma, pixels
noise:
  std: [0.0, 8.0]              # extra Gaussian pixel noise (uint8 levels) on top of sensors.camera.noise_std
jpeg:
  probability: 0.5             # share of episodes whose frames go through JPEG compression
  quality: [20, 90]            # cv2.imencode quality of those
