# The C·ASE baseline (Dou et al. 2023) on the 12-clip Sword&Shield subset `ss12`, trained in this
# engine and scaled like cpu-ss12.yaml and cpu-ss12-calm.yaml (same environments, PPO,
# policy/value/discriminator sizes and budget), so the three methods compare at equal samples and
# wall-clock time:
#   unimax data subset ase-sword-shield --preset ss12 --out runs/ss12/manifest.yaml
#   unimax train --preset cpu-ss12-case
#   unimax eval runs/case_cpu_ss12 --motions runs/ss12/manifest.yaml --encoder runs/encoder_ss12 \
#     --set completeness.repeats=5 --out runs/eval_case_ss12
# C·ASE needs no stage-1 encoder (eval's --encoder only judges controllability) and has no progress
# encoding (the `skills` section is unused). One skill label per clip, as in C·ASE's 87-skill
# setup (train_87.sh). docs/BASELINES.md says what of C·ASE is implemented and what is left out.
method: case
motions: runs/ss12/manifest.yaml
encoder: ""
out: runs/case_cpu_ss12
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
  # C·ASE's D reads 20 frames (train_87.sh --numAMPObsSteps 20), CALM's 10; all three presets use the
  # paper's transitions (s_t, s_t+1), so D and q see the same samples for every method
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
  disc_dropout: 0.1  # C·ASE's element-wise feature masking (--if_dropout --dropout_rate 0.1)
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
    reduction: calm  # C·ASE's 0.5 · (BCE(positives) + BCE(policy)), CALM's too; it has no mismatched negatives
case:
  latent_dim: 16  # train_87.sh --style_latent_size 16: z on S^15 beside the 12-way one-hot label
  # C·ASE: 1024-512. q runs on every rollout transition (the reward) and forward and backward on
  # every PPO mini-batch, like the policy; 4x narrower, as cpu-ss12 makes the policy and D
  # (1024-1024-512 -> 256-128), it costs about what D costs per sample
  encoder_hidden: [256, 128]
  learning_rate: 0.0002  # C·ASE trains q with the policy's optimizer: the policy's learning rate here
  encoder_coef: 5.0
  disc_reward_weight: 0.5
  encoder_reward_weight: 0.5
  encoder_reward_scale: 1.0
  diversity_coef: 0.01
  diversity_target: 1.0
  latent_steps_min: 1
  latent_steps_max: 150
  focal: true
  # C·ASE starts at epoch 2500 of 2048 environments x 32 steps (164M samples), more than this whole
  # run makes (cpu-ss12 made 49.7M samples in 108 minutes); 100 iterations (3.3M samples, a few
  # percent of the run) keep its reason -- D's scores mean something before they steer which
  # skills are practised -- inside the budget
  focal_start_iteration: 100
  focal_forget_rate: 0.1
  focal_alpha: 0.1  # train_87.sh --alpha 0.1
  focal_floor: 0.01
