# Stage 1: the classification-based encoder (paper Section 5; Adam lr 0.01, 2000 epochs).
# These are the dataclass defaults of unimax.encoder.config.EncoderConfig, spelled out.
#   unimax encoder train --motions DIR --out runs/encoder_x --preset encoder --set train.seed=1
features:
  name: amp            # the discriminator's per-frame observation (warrior: 140-D)
  window_frames: 60    # 2 s at 30 fps
  fps: 30.0
  stride_frames: 1     # every overlapping window is a sample (6819 on Sword&Shield)
  std_floor: 0.01
  clip: 5.0
network:
  arch: mlp
  frame_dim: 16        # shared per-frame projection 140 -> 16 before the flattened-window MLP
  hidden: [256]
  embedding_dim: 64
  head_bias: false
train:
  method: classification
  epochs: 2000
  lr: 0.01
  batch_size: 0        # full batch: one Adam step per epoch
  weight_decay: 0.0
  class_balanced: false
  merge_identical_clips: true   # byte-identical clips (3 pairs in Sword&Shield) train as one class, share one center
  metric_loss: cosine     # method=metric: mean cross-clip cosine (= max mean squared distance), or contrastive
  metric_margin: 1.4142
  metric_anchors: 512
  seed: 0
  log_every: 10
  threads: 0
uniformity:
  samples_per_center: 1000
  repeats: 5
  seed: 1234
neighbours: [WalkRight01, 4xCombo01, RunForward, Idle_Alert]
