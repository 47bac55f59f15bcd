# A run that shows learning on 2 CPU cores within an hour: the built-in clips (or pass
# motions=... for a 4-8 clip subset of Sword&Shield), small networks, 256 environments.
# Real motion capture is much easier to balance than the authored built-in clips; the
# subset that reaches ~2x-chance controllability in an hour on 2 cores (issue 5's note):
#   unimax data subset ase-sword-shield --clips Idle_Battle Atk_SlashDown Atk_Stab \
#       Shield_BlockUp Shield_BlockDown --out runs/ss5/manifest.yaml
#   unimax encoder train --motions runs/ss5/manifest.yaml --out runs/encoder_ss5
#   unimax train --preset cpu-small --set motions=runs/ss5/manifest.yaml --set encoder=runs/encoder_ss5 \
#       --set skills.center_prob=1.0 --set time_limit_minutes=58
motions: ""            # "" = the built-in clips (unimax/motion/builtin)
encoder: runs/encoder_builtin
out: runs/unimax_cpu_small
total_samples: 20_000_000   # more than an hour makes (11.4M on one core): stop with time_limit_minutes
horizon: 32
seed: 0
torch_threads: 2
checkpoint_every: 20
snapshot_every: 100    # policy snapshots (~0.8M samples apart) for `unimax judge`
env:
  character: warrior
  num_envs: 256
  threads: 2
  episode_length: 300
  init_mode: hybrid
  hybrid_prob: 0.5
  disc_history: 2      # the paper's transition pair (s_t, s_t+1)
ppo:
  learning_rate: 0.0002
  num_epochs: 5
  num_mini_batches: 4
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
  # CALM fixes log-std at -2.9 for billions of samples; on a CPU budget a learned std from
  # exp(-1.6) = 0.2 learns balance about twice as fast per sample (issue 5's note)
  log_std: -1.6
  learn_log_std: true
skills:
  center_prob: 0.5
  kappa: 50.0
  stage_length: 0.5
disc:
  # 2e-5 (CALM's rate): a discriminator that wins less quickly leaves a more informative
  # reward; at 1e-4 episodes were 39.6 steps long after 6M samples, at 2e-5 54.4
  learning_rate: 0.00002
  batch_size: 1024
  mini_batches: 2
  replay_capacity: 50000
  replay_keep_prob: 0.1
  reward_scale: 2.0
