"""Time the exact reconstruction score: 512 rollouts x 600 steps against every Sword&Shield frame.

    python benchmarks/reconstruction_score.py [--motions DIR] [--rollouts 512] [--steps 600] [--threads 2]

Generated frames come from a "noisy imitator": the kinematic oracle replaying random
clips from random times, each rollout moved to a random place and heading (the score
must not care) and perturbed by Gaussian noise on every body position (σ = 5 cm) and
on the root velocity (σ = 0.3 m/s; ``--noise`` scales both). The cost of the exact
score does not depend on what the frames are; ``--frames FILE`` scores saved features instead (a ``torch.save``d dict
with ``pose`` (N, 3B) and ``root_vel`` (N, 3), e.g. ``generated_features.pt`` from
``unimax eval``).

Prints the wall and CPU seconds of feature extraction and scoring, and last the coverage
figure: ``coverage=<fraction of reference frames with s > 0.5>``.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from unimax.character import load_character  # noqa: E402
from unimax.eval.features import FrameFeatures, frame_features, reference_features  # noqa: E402
from unimax.eval.reconstruction import ScoreConstants, reconstruction_scores, sensitivity  # noqa: E402
from unimax.eval.reference import KinematicOracle, _rotate_xy  # noqa: E402
from unimax import rotations as rot  # noqa: E402
from unimax.motion.motion_lib import MotionLib  # noqa: E402

DEFAULT_MOTIONS = Path(__file__).resolve().parents[2] / "shared" / "data" / "ase_sword_shield"


def noisy_imitator(lib: MotionLib, rollouts: int, steps: int, seed: int, noise: float = 0.05) -> FrameFeatures:
    g = torch.Generator().manual_seed(seed)
    oracle = KinematicOracle(lib)
    clips = lib.sample_clips(rollouts, generator=g)
    times = lib.sample_times(clips, generator=g)
    traj = oracle.generate(clips, times, steps, record=("body_pos", "root_rot", "root_vel"))
    n, t = traj.num, traj.steps
    yaw = (torch.rand(n, generator=g) * 2 * math.pi).reshape(n, 1).expand(n, t)
    shift = (torch.rand(n, 1, 2, generator=g) - 0.5) * 200.0  # anywhere in a 200 m square
    body = _rotate_xy(yaw, traj.body_pos)
    body[..., :2] += shift.unsqueeze(2)
    body = body + noise * torch.randn(body.shape, generator=g)
    vel = _rotate_xy(yaw, traj.root_vel) + 6.0 * noise * torch.randn(traj.root_vel.shape, generator=g)
    half = 0.5 * yaw
    qz = torch.stack([torch.zeros_like(half), torch.zeros_like(half), torch.sin(half), torch.cos(half)], -1)
    root_rot = rot.quat_mul(qz, traj.root_rot)
    return frame_features(body, root_rot, vel)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--motions", type=Path, default=DEFAULT_MOTIONS, help="reference dataset (default: ../shared/data/ase_sword_shield)")
    parser.add_argument("--rollouts", type=int, default=512)
    parser.add_argument("--steps", type=int, default=600)
    parser.add_argument("--threads", type=int, default=2, help="scoring worker threads")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--frames", type=Path, default=None, help="score saved generated features instead of the noisy imitator")
    parser.add_argument("--noise", type=float, default=0.05, help="noisy imitator: σ of the body-position noise in m (velocity noise is 6x this in m/s)")
    parser.add_argument("--sensitivity", action="store_true", help="also print coverage with k_pose or k_vel scaled by 1/4 ... 4 (before the timing lines)")
    args = parser.parse_args(argv)
    if not args.motions.exists():
        print(f"no dataset at {args.motions} (fetch it with: unimax data fetch ase-sword-shield)", file=sys.stderr)
        return 2

    lib = MotionLib.from_path(args.motions, load_character("warrior"))
    ref = reference_features(lib)
    if args.frames is not None:
        saved = torch.load(args.frames, map_location="cpu", weights_only=True)
        gen = FrameFeatures(saved["pose"].float(), saved["root_vel"].float())
    else:
        t0 = time.perf_counter()
        gen = noisy_imitator(lib, args.rollouts, args.steps, args.seed, args.noise)
        print(f"generated {len(gen)} frames (noisy imitator, σ = {args.noise} m, {6 * args.noise:.2f} m/s) in {time.perf_counter() - t0:.1f} s")

    constants = ScoreConstants()
    if args.sensitivity:
        for row in sensitivity(ref, gen, constants, [0.25, 0.5, 2.0, 4.0], threads=args.threads):
            print(f"sensitivity {row['varied']} x{row['factor']:g} (k_pose={row['k_pose']:g}, k_vel={row['k_vel']:g}): coverage={row['coverage']:.4f}")
    wall0, cpu0 = time.perf_counter(), time.process_time()
    scores = reconstruction_scores(ref, gen, constants, threads=args.threads)
    wall, cpu = time.perf_counter() - wall0, time.process_time() - cpu0
    pairs = len(ref) * len(gen)
    print(f"reference frames={len(ref)} generated frames={len(gen)} pairs={pairs:.3e} threads={args.threads}")
    print(f"score_seconds={wall:.1f} cpu_seconds={cpu:.1f} ns_per_pair_wall={wall / pairs * 1e9:.2f}")
    print(f"coverage={float((scores > constants.threshold).double().mean()):.4f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
