# The paper's method as written (Embedding Expansion p = 0.5, kappa = 50; motion-progress
# encoding) on the 12-clip Sword&Shield benchmark subset `ss12`, sized for 2 CPU cores and a
# run of at most 150 minutes (docs/EXPERIMENTS.md has what was tried and what it did):
#   unimax data subset ase-sword-shield --preset ss12 --out runs/ss12/manifest.yaml
#   unimax encoder train --motions runs/ss12/manifest.yaml --out runs/encoder_ss12
#   unimax train --preset cpu-ss12
# Throughput: 1024 environments (the physics runs ~1.5x faster per sample than at 256) and
# 2 PPO epochs (updates are compute-bound on 2 cores; at 5 epochs they took 40% of the time).
motions: runs/ss12/manifest.yaml
encoder: runs/encoder_ss12
out: runs/unimax_cpu_ss12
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
  joint_limits: hard  # the hips cannot be pushed through their ranges (docs/EXPERIMENTS.md, "Three levers stacked")
ppo:
  learning_rate: 0.0002
  late_learning_rate: 0.00005   # from 25M samples on: PPO runs hot once the policy stands (docs/EXPERIMENTS.md)
  late_after_samples: 25_000_000
  anneal_log_std_to: -2.9  # the policy's noise annealed to ASE's sigma = 0.055 over 40-45M samples (same section)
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
  center_prob: 0.5
  kappa: 50.0
  stage_length: 0.5
disc:
  learning_rate: 0.00002
  batch_size: 2048
  mini_batches: 2
  replay_capacity: 50000
  replay_keep_prob: 0.1
  reward_scale: 2.0
  action_rate_weight: 0.3  # the smooth-actions cost, once the policy stands (from 9.8M; same section)
  action_rate_scale: 10.0
  motion_costs_start_samples: 9_830_400
