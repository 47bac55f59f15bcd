# High-level task training (`unimax train-task`, paper Sec. 6.1) on 2 CPU cores: ω(z̄ | s, g) over the
# frozen ss12 controller. `--task location|steering|strike` picks the task, `--style CLIP --w-style W` adds
# the style reward uᵀz; e.g.
#   unimax train-task --task location --llc models/ss12 --set out=runs/task_location
#   unimax train-task --task strike --llc models/ss12 --set out=runs/task_strike   (a pillar per environment; mujoco backend)
#   unimax train-task --task location --llc models/ss12 --style RunForward --w-style 0.5 --set out=runs/task_location_run
# One iteration = 32 high-level steps x 256 environments x k = 5 control steps (41k control steps).
llc: models/ss12
out: runs/task
total_samples: 100_000_000
llc_steps: 5            # ASE's llc_steps: omega acts at 6 Hz, the controller at 30 Hz
horizon: 32
seed: 0
torch_threads: 2
checkpoint_every: 10
env:                    # character, sim_hz, control_hz and the fall rule left at their defaults take the controller's
  character: warrior
  num_envs: 256
  threads: 2
  episode_length: 300   # 10 s, as ASE's location and heading tasks
  init_mode: default    # ASE's stateInit Default: every episode from the standing pose (no motions needed)
  disc_history: 1       # the task policy reads no discriminator frames
task:
  name: location
  change_steps_min: 100 # ASE: a new target / command every 100-200 control steps
  change_steps_max: 200
reward:
  task_weight: 1.0
  style_weight: 0.0
  style_clip: ""
ppo:
  learning_rate: 0.0002
  num_epochs: 5
  num_mini_batches: 4
  clip: 0.2
  value_clip: 0.2
  value_coef: 2.5
  bound_coef: 10.0      # ASE bounds_loss_coef: keeps the means of z̄ inside [-1, 1]
  max_grad_norm: 1.0
  gamma: 0.99
  lam: 0.95
networks:
  actor_hidden: [256, 128]
  critic_hidden: [256, 128]
  log_std: -2.3         # ASE: fixed sigma exp(-2.3) on z̄
  learn_log_std: false
  actor_out_gain: 0.2    # z̄'s first means of norm ~1.6 against noise of norm 0.8: z follows the state from the start
