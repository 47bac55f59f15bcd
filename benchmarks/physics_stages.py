"""What the environment's physics costs beyond raw stepping: the final velocity stage and the ground sensors.

    python benchmarks/physics_stages.py --envs 1024 --threads 2

``CharacterEnv`` steps ``mujoco.batch`` with ``stage=mjSTAGE_VEL`` (observations and contacts at
the new state) on a model with one contact sensor per body; ``benchmarks/sim_throughput.py``'s
raw reference steps the sensor-free model without it. This measures, in alternating rounds in
one process, the time per control step of

- raw: the character model, ``step(nstep)`` (the reference of ``sim_throughput.py``);
- raw, persistent: the same on a ``persistent`` batch (what persistence alone changes);
- raw + final stage: the same with ``stage=mjSTAGE_VEL``;
- sensors + final stage: the environment's model (with ground sensors), ``stage=mjSTAGE_VEL``;
- env physics: the same on a ``persistent`` batch (the environment's default), whose next
  step starts from the final stage instead of recomputing it;

with the same random PD targets. The last line, ``ratio: X``, is raw / env physics: the
throughput ratio the environment would reach if everything outside the physics were free.
"""

from __future__ import annotations

import argparse
import statistics
import time

import mujoco
import mujoco.batch
import numpy as np

from unimax.character import load_character
from unimax.sim.model import build_sim_model

VEL = int(mujoco.mjtStage.mjSTAGE_VEL)
NONE = int(mujoco.mjtStage.mjSTAGE_NONE)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--envs", type=int, default=1024)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--character", default="warrior")
    parser.add_argument("--substeps", type=int, default=4)
    parser.add_argument("--rounds", type=int, default=6)
    parser.add_argument("--seconds", type=float, default=1.0, help="duration of each measurement in a round")
    parser.add_argument("--action-scale", type=float, default=1.0, help="random actions uniform in [-s, s] (1: as sim_throughput.py)")
    args = parser.parse_args()

    character = load_character(args.character)
    offset, scale = character.pd_target_offset_scale()
    rng = np.random.default_rng(0)

    def batch(model: mujoco.MjModel, persistent: bool = False) -> mujoco.batch.Batch:
        b = mujoco.batch.Batch(model, nsim=args.envs, nthread=args.threads, persistent=persistent)
        b.bind("qpos")[:] = character.standing_qpos()
        b.forward()
        return b

    cases = {
        "raw": (batch(character.model), NONE),
        "raw, persistent": (batch(character.model, persistent=True), NONE),
        "raw + final stage": (batch(character.model), VEL),
        "sensors + final stage": (batch(build_sim_model(character, 120.0)), VEL),
        "env physics (persistent: + sensors)": (batch(build_sim_model(character, 120.0), persistent=True), VEL),
    }
    times: dict[str, list[float]] = {name: [] for name in cases}
    for _ in range(args.rounds):
        for name, (b, stage) in cases.items():
            ctrl = b.bind("ctrl")
            calls, start = 0, time.perf_counter()
            while time.perf_counter() - start < args.seconds:
                ctrl[:] = offset + scale * rng.uniform(-args.action_scale, args.action_scale, size=ctrl.shape)
                b.step(nstep=args.substeps, stage=stage)
                calls += 1
            times[name].append((time.perf_counter() - start) / calls)
    print(f"character {character.name}, envs {args.envs}, threads {args.threads}, substeps {args.substeps}, actions in +-{args.action_scale}")
    raw = np.array(times["raw"])
    for name, t in times.items():
        rel = statistics.median((np.array(t) / raw).tolist())
        print(f"{name:36s} {1e3 * statistics.median(t):7.1f} ms per control step   x{rel:.3f} of raw (median of per-round ratios)")
    ratio = statistics.median((raw / np.array(times["env physics (persistent: + sensors)"])).tolist())
    print(f"ratio: {ratio:.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
