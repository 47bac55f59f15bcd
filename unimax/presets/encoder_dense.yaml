# The flattened-window MLP without the per-frame projection: 8400 -> 512 -> 256 -> 64.
# About 5-10x the compute of the default per epoch (2000 epochs do not fit 10 min on 2 cores).
network:
  frame_dim: 0
  hidden: [512, 256]
