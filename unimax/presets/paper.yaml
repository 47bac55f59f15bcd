# The paper's setup (Sword&Shield, 87 clips) with CALM's hyperparameters: a GPU run.
motions: ""            # set to the Sword&Shield manifest, e.g. ~/.cache/unimax/data/ase_sword_shield/dataset_reallusion_sword_shield.yaml
encoder: runs/encoder_sword_shield
out: runs/unimax_paper
total_samples: 6_000_000_000
horizon: 32
checkpoint_every: 100
env:
  character: warrior
  backend: mjx
  num_envs: 3072
  episode_length: 300
  init_mode: hybrid
  hybrid_prob: 0.5
  disc_history: 2
ppo:
  learning_rate: 0.00002
  num_epochs: 6
  num_mini_batches: 6
  clip: 0.2
  value_clip: null
  value_coef: 5.0
  bound_coef: 10.0
  max_grad_norm: null
  gamma: 0.99
  lam: 0.95
networks:
  actor_hidden: [1024, 1024, 512]
  critic_hidden: [1024, 1024, 512]
  disc_hidden: [1024, 1024, 512]
  log_std: -2.9
skills:
  center_prob: 0.5
  kappa: 50.0
  stage_length: 0.5
disc:
  learning_rate: 0.00002
  batch_size: 4096
  mini_batches: 6
  replay_capacity: 200000
  replay_keep_prob: 0.01
  reward_scale: 2.0
  loss:
    grad_penalty: 5.0
    logit_reg: 0.01
    weight_decay: 0.0001
