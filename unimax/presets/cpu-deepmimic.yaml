# The paper's method (Embedding Expansion p = 0.5, kappa = 50; motion-progress encoding) on the
# humanoid with DeepMimic's 22 public humanoid3d clips (the paper's MSA set is not public), sized
# for 2 CPU cores like cpu-ss12 (same envs, networks and PPO; chance controllability 1/22 = 4.5%):
#   unimax data fetch deepmimic-humanoid        # or, for a copy already on disk:
#   unimax data manifest deepmimic-humanoid --dest DIR --out runs/deepmimic_humanoid/manifest.yaml
#   unimax encoder train --motions runs/deepmimic_humanoid/manifest.yaml --character humanoid --out runs/encoder_deepmimic
#   unimax train --preset cpu-deepmimic           # (motions=deepmimic-humanoid after a fetch)
# Falls: the getup (48-62% of their frames), crawl (21%), roll (18%) and cartwheel (5%) clips hold
# frames where ASE's fall rule is true on the reference itself, so with early termination their
# ground phases end an episode and cannot be imitated; env.early_termination=false is the lever
# for those clips, at the cost of many floor samples early in training. Kept on, as in cpu-ss12.
motions: runs/deepmimic_humanoid/manifest.yaml
encoder: runs/encoder_deepmimic
out: runs/unimax_cpu_deepmimic
total_samples: 200_000_000  # more than 150 minutes make: stop with time_limit_minutes
time_limit_minutes: 150
horizon: 32
seed: 0
torch_threads: 2
checkpoint_every: 50
snapshot_every: 100
env:
  character: humanoid
  # 150 Hz physics (5 substeps), not 120: at 120 Hz the explicit PD stiffness on the lightest joints
  # is near the integrator's stability limit, and random actions from the clips' first frames blow up
  # 55% of 5-s rollouts (0% at 150 Hz; ASE's own MJCF uses 180 Hz); docs/EXPERIMENTS.md
  sim_hz: 150.0
  num_envs: 1024
  threads: 2
  episode_length: 300
  init_mode: hybrid
  hybrid_prob: 0.5
  disc_history: 2
  compile_observations: true
ppo:
  learning_rate: 0.0002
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
