"""Task names to task classes.

``strike`` (ASE's ``humanoid_strike.py``: walk to a pillar and knock it over) is named in the
configuration but not built yet. What it needs, none of which exists today:

1. A pillar per environment in the physics: ``unimax.character`` builds one MJCF with the
   character alone, and ``mujoco.batch`` simulates copies of that one model. The strike model
   needs a free-jointed box body (ASE's ``strike_target.urdf``: 0.4 × 0.4 × 1.8 m, density 30)
   added to the character's MJCF (``mujoco.MjSpec``) for the ``mujoco`` backend
   (``unimax.sim.mujoco_backend``): its pose lives in ``qpos[nq_char:]`` / ``qvel[nv_char:]``,
   so ``BatchedSim.set_state`` (which writes the character's coordinates only) needs a way to
   place it on reset, ``SimFrame`` a target pose/velocity field, and ``state_dict`` its coordinates.
2. Character-vs-pillar collisions: the character's geoms collide with the floor only
   (contype/conaffinity), so the pillar's geoms need collision bits shared with the character's
   and the floor's; and ``SimFrame.contact`` is body-vs-ground from touch sensors, so a per-body
   "touches the pillar" mask is needed, read from MuJoCo's contact list (``data.contact`` geom
   pairs → ``model.geom_bodyid``; ``mujoco.batch`` binds ``ncon``/contacts, check they hold values)
   and tested against it. The MJX backend needs the same pairs (MJX supports box-capsule, box-box).
3. The task (ASE ``humanoid_strike.py``): pillars at 0.5-10 m from the character; observation (15)
   = pillar position (height absolute), rotation (tan-norm), linear and angular velocity, in the
   heading frame; reward 0.6 · max(1 - up·z_pillar, 0) + 0.4 · (location velocity term toward
   it), 1 once up·z_pillar < 0.2 (success: knocked over); early termination when the pillar is
   touched and a body other than the strike bodies (sword, right hand, right lower arm) touches
   anything (ASE's ``compute_humanoid_reset``), via :attr:`TaskStep.terminated`.
"""

from __future__ import annotations

import torch

from unimax.tasks.config import TaskConfig
from unimax.tasks.location import LocationTask
from unimax.tasks.steering import SteeringTask
from unimax.tasks.task import Task

TASKS: dict[str, type[Task]] = {"location": LocationTask, "steering": SteeringTask}


def make_task(cfg: TaskConfig, num_envs: int, dt: float, seed: int = 0, device: torch.device | str = "cpu") -> Task:
    """The task ``cfg.name`` for ``num_envs`` environments stepping every ``dt`` seconds."""
    if cfg.name not in TASKS:
        raise ValueError(
            f"task {cfg.name!r} is not implemented yet (it needs a pillar per environment and character-vs-pillar contacts in the "
            f"mujoco backend: unimax/tasks/registry.py lists what); available: {sorted(TASKS)}"
        )
    return TASKS[cfg.name](cfg, num_envs, dt, seed, device)
