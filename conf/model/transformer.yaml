# Transformer sequence core (the paper's model): state token + H action tokens, causal mask.
kind: transformer
image_size: [48, 80]
conv_channels: [16, 32, 48, 64]
conv_depth: 0         # residual 3x3 stride-1 convs after each strided conv (deeper image path, few weights)
embed_dim: 32
state_tokens: 4       # the image enters as 4 tokens of embed_dim: a 128-d image path, 3 more tokens per candidate
num_layers: 2
num_heads: 2
ff_dim: 64
dropout: 0.0
frames: 1            # 2 = also an earlier image, stacked: motion, and the ground now under the car
frame_gap_steps: 1   # that image is this many steps (strides) earlier
speed_input: false   # true = the car's speed at the start (scaled like the throttle) joins the image state
speed_scale: 3.0     # m/s that map to speed feature 1
causal: true          # false = the ablation where step t also sees later actions
logvar_min: -6.0      # bounds of the displacement log-variance (normalised units)
logvar_max: 3.0
