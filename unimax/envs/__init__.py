"""Vectorized torch environments of simulated characters.

- :mod:`unimax.envs.observations` — policy and discriminator observations (one code path
  for simulated and reference states);
- :mod:`unimax.envs.config` — :class:`CharacterEnvConfig`;
- :mod:`unimax.envs.character_env` — :class:`CharacterEnv` (PD control, starts, terminations,
  discriminator history);
- :mod:`unimax.envs.history` — the per-environment frame history;
- :mod:`unimax.envs.gym_adapter` — a Gymnasium ``VectorEnv`` view (needs ``gymnasium``).

Import from the modules themselves; the package exports nothing, so importing one module
never loads the others.
"""
