"""Watch a trained controller: one clip after another, each conditioned on its center u_i.

Every character starts from its clip's first reference frame, conditioned on u_i with
motion-progress encoding (what interactive control does), and the simulated states are
rendered side by side with the clip's name as a title card in the contact sheet.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from unimax.eval.config import EvalConfig
from unimax.eval.loading import load_skill_space, load_subject
from unimax.eval.rollout import ALL_FIELDS, StartSpec
from unimax.motion.check import qpos_trajectory
from unimax.motion.motion_lib import MotionLib
from unimax.viz.render import render_qpos_frames, write_contact_sheet, write_video


def record_policy(checkpoint: str, motion_lib: MotionLib, out: str | Path, steps: int = 150, encoder: str = "", width: int = 320, height: int = 240) -> list[Path]:
    """Roll out every clip's center for ``steps`` control steps; write ``out``.mp4 and ``out``.png."""
    cfg = EvalConfig(encoder=encoder)
    space = load_skill_space(cfg, motion_lib, [checkpoint])
    subject = load_subject(checkpoint, motion_lib, space, cfg)
    n = motion_lib.num_clips
    clips = torch.arange(n)
    z = space.centers[clips]
    traj = subject.generate(z, StartSpec.reference(clips), steps, use_progress=torch.ones(n, dtype=torch.bool), record=ALL_FIELDS)
    frames: list[np.ndarray] = []
    sheet: list[np.ndarray] = []
    for i in range(n):
        qpos = qpos_trajectory(traj.fields["root_pos"][i].double().numpy(), traj.fields["root_rot"][i].double().numpy(), traj.fields["dof_pos"][i].double().numpy())
        rendered = render_qpos_frames(motion_lib.character, qpos, width=width, height=height)
        frames.extend(rendered)
        sheet.extend(rendered[:: max(1, len(rendered) // 4)][:4])
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    video = write_video(frames, out.with_suffix(".mp4"), fps=30.0)
    png = write_contact_sheet(sheet, out.with_suffix(".png"), columns=4, title=" | ".join(motion_lib.clip_names))
    return [video, png]


def register(sub) -> None:
    p = sub.add_parser("watch", help="render a trained controller performing every clip (u_i from each clip's first frame): MP4 + contact sheet")
    p.add_argument("checkpoint", help="run folder, checkpoint.pt or model folder (models/ss12)")
    p.add_argument("--motions", required=True, help="the dataset it was trained on (manifest, folder or file)")
    p.add_argument("--out", required=True, help="output stem: writes OUT.mp4 and OUT.png")
    p.add_argument("--steps", type=int, default=150, help="control steps per clip (30 per second)")
    p.add_argument("--size", type=int, nargs=2, default=(320, 240), metavar=("W", "H"))
    p.set_defaults(func=_run_watch)


def _run_watch(args) -> int:
    from unimax.character import load_character
    from unimax.learning.checkpoint import read_trainer_checkpoint

    character = load_character(read_trainer_checkpoint(args.checkpoint)["character"])
    lib = MotionLib.from_path(args.motions, character)
    for path in record_policy(args.checkpoint, lib, args.out, steps=args.steps, width=args.size[0], height=args.size[1]):
        print(f"wrote {path}")
    return 0
