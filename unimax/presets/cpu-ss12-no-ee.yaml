# Ablation 1 of the paper (Section 7.4, Figure 10: "without Embedding Expansion"): cpu-ss12
# with z = u always (skills.center_prob 1.0, so kappa is unused and every environment carries
# the motion-progress encoding). Everything else is cpu-ss12's, so the two runs compare at equal
# budget; only the two keys marked "ablation" differ (tests/test_ablation_presets.py checks it).
#   unimax train --preset cpu-ss12-no-ee
#   unimax eval runs/unimax_cpu_ss12_no_ee/checkpoint.pt --protocol all --out runs/eval_ss12_no_ee
motions: runs/ss12/manifest.yaml
encoder: runs/encoder_ss12
out: runs/unimax_cpu_ss12_no_ee  # ablation: its own run folder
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
  num_mini_batches: 16   # 2048 transitions each, as cpu-small's at 256 envs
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
skills:
  center_prob: 1.0  # ablation: no Embedding Expansion (z = u in every environment)
  kappa: 50.0
  stage_length: 0.5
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
