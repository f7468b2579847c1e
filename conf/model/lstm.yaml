# BADGR baseline: the image embedding initialises the LSTM state, actions are its inputs.
kind: lstm
image_size: [48, 80]
conv_channels: [16, 32, 48, 64]
conv_depth: 0         # residual 3x3 stride-1 convs after each strided conv (deeper image path, few weights)
embed_dim: 32
state_tokens: 4       # image embedding of 4 x embed_dim (the same encoder as the transformer) sets the state
num_layers: 1
num_heads: 2          # unused by the LSTM, kept so both configs have the same keys
ff_dim: 64            # unused by the LSTM
dropout: 0.0
frames: 1            # 2 = also an earlier image, stacked: motion, and the ground now under the car
frame_gap_steps: 1   # that image is this many steps (strides) earlier
speed_input: false   # true = the car's speed at the start (scaled like the throttle) joins the image state
speed_scale: 3.0     # m/s that map to speed feature 1
causal: true          # an LSTM is causal by construction
logvar_min: -6.0
logvar_max: 3.0
