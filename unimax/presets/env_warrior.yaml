# The warrior character environment with ASE/CALM's conventions (CharacterEnvConfig).
# Load with: unimax.config.load_config(CharacterEnvConfig, "env_warrior", ["num_envs=256"])
character: warrior
motion_file: ase-sword-shield   # a path, or a dataset name resolved with unimax.data.fetch.default_data_dir
backend: mujoco
mjx_impl: jax
num_envs: 1024
threads: 0            # mujoco.batch worker threads (0: all CPUs)
sim_hz: 150.0         # ASE/CALM: 120; ours is explicit PD, stable from 150 (docs/EXPERIMENTS.md)
control_hz: 30.0      # 5 physics substeps per action
episode_length: 300   # control steps (10 s)
init_mode: hybrid     # default | start | random | hybrid
hybrid_prob: 0.5
early_termination: true
termination_height: 0.15
termination_rule: and # ASE: a non-foot body touches the ground AND a non-foot body is below the height
disc_history: 10
torch_threads: 1      # torch intra-op threads inside env.step (restored after; 0: unchanged)
compile_observations: false  # torch.compile the observation functions (faster steps, slower start)
state_limit: 10000.0
seed: 0
