# The CALM baseline (Tessler et al. 2023) on the 12-clip Sword&Shield subset `ss12`, trained in
# this engine and scaled like cpu-ss12.yaml (same environments, PPO, policy/value/discriminator
# sizes and budget), so the two methods compare at equal samples and wall-clock time:
#   unimax data subset ase-sword-shield --preset ss12 --out runs/ss12/manifest.yaml
#   unimax train --preset cpu-ss12-calm
#   unimax eval runs/calm_cpu_ss12 --motions runs/ss12/manifest.yaml --out runs/eval_calm_ss12
# CALM needs no stage-1 encoder and has no progress encoding (the `skills` section is unused).
# docs/BASELINES.md says what of CALM is implemented and what is left out.
method: calm
motions: runs/ss12/manifest.yaml
encoder: ""
out: runs/calm_cpu_ss12
total_samples: 200_000_000  # more than 150 minutes make: stop with time_limit_minutes
time_limit_minutes: 150
horizon: 32
seed: 0
torch_threads: 2
checkpoint_every: 50
snapshot_every: 100
env:
  character: warrior
  num_envs: 1024
  threads: 2
  episode_length: 300
  init_mode: hybrid
  hybrid_prob: 0.5
  disc_history: 2
  compile_observations: true
  joint_limits: hard  # as cpu-ss12
ppo:
  learning_rate: 0.0002
  late_learning_rate: 0.00005   # as cpu-ss12: from 25M samples on
  late_after_samples: 25_000_000
  anneal_log_std_to: -2.9  # as cpu-ss12
  anneal_log_std_from_samples: 40_000_000
  anneal_log_std_over_samples: 5_000_000
  num_epochs: 2
  num_mini_batches: 16   # 2048 transitions each, as cpu-ss12's
  clip: 0.2
  value_clip: 0.2
  value_coef: 2.5
  bound_coef: 10.0
  max_grad_norm: 1.0
  gamma: 0.99
  lam: 0.95
networks:
  actor_hidden: [256, 128]
  critic_hidden: [256, 128]
  disc_hidden: [256, 128]
  log_std: -1.6
  learn_log_std: true
disc:
  learning_rate: 0.00002
  batch_size: 2048
  mini_batches: 2
  replay_capacity: 50000
  replay_keep_prob: 0.1
  reward_scale: 2.0
  action_rate_weight: 0.3  # as cpu-ss12
  action_rate_scale: 10.0
  motion_costs_start_samples: 9_830_400
  loss:
    reduction: calm  # CALM's 0.5 · (BCE(positives) + BCE(negatives)); it has no mismatched negatives
calm:
  window_frames: 60
  latent_dim: 64
  # CALM: 1024-1024-512. E's first layer reads a whole window (60 frames x 140 = 8400 inputs) and,
  # because the policy's gradient reaches E through z, it runs forward and backward on every
  # distinct rollout window (~1.5-2k per iteration at 1024 envs) in each of the 32 PPO mini-batches:
  # at 1024 units that alone would cost several times cpu-ss12's whole update on 2 cores. 12 clips
  # need far less capacity than CALM's 87.
  encoder_hidden: [128, 64]
  learning_rate: 0.0002  # CALM trains E with the policy's optimizer: the policy's learning rate here
  regularization_coef: 0.1
  uniformity_weight: 0.5
  regularization_batch: 256  # CALM 4096 per mini-batch; 256 windows + 256 pairs keep E's share small
  disc_windows: 256  # 2048 positives drawn inside 256 encoded windows per D step (CALM: one window each)
  latent_steps_min: 10
  latent_steps_max: 150
