"""An imitation reward for center-conditioned episodes: how close the character is to its clip's frame.

Not the paper's reward. When an environment is conditioned on a clip's center u_m with
motion-progress encoding, the policy is asked to perform clip m from a known time, so the
frame it should be in is known: ``lib.state(m, t)``. This term rewards being near it, with
DeepMimic's reward (Peng et al. 2018, Eq. 6–10, its weights and scales) written on the
discriminator's per-frame observation (the same function of state for the dataset and the
simulation, heading-invariant):

    r_track = 0.65·exp(−2·e_pose) + 0.10·exp(−0.1·e_vel) + 0.15·exp(−40·e_key) + 0.10·exp(−10·e_root)

with e_pose = ½ Σ_joints ‖Δ tan-norm‖² (≈ Σ θ², the squared joint-rotation angles), e_vel =
Σ ‖Δ joint velocity‖², e_key = Σ_key bodies ‖Δ position in the heading frame‖² (m²), e_root =
Δ height² + ½‖Δ root tan-norm‖² + 0.1·‖Δ root velocities‖². A sum of terms, not a product, so a
policy that flails (velocities far off) is still paid for its pose. ``sharpness`` multiplies
every scale (1 = DeepMimic's).

A second, separate term (``disc.travel_weight``; docs/EXPERIMENTS.md, "what controllability does not
see: travel") rewards travelling like the clip: r_travel = exp(−scale·(‖Δv_xy‖² + Δω_z²)) on the
root's horizontal velocity in the heading frame and its yaw rate, the two things a policy can get
wrong while every pose matches (running on the spot, drifting round while it stands).

Both are paid only while t is inside the clip (after its end the progress encoding is void and the
policy is no longer told where it should be) and never for vMF-conditioned environments, which
keep the style reward alone; the one exception is ``disc.travel_vmf``, which pays those the windowed
travel term against their clip's mean travel (:meth:`TrackingReward.mean_travel`), since the
embeddings a high-level policy holds are the ones without a motion time. docs/EXPERIMENTS.md says why it exists: at CPU budgets the style
reward alone teaches neither balance nor obedience to z fast enough.
"""

from __future__ import annotations

import torch
from torch import Tensor

from unimax.character.character import Character
from unimax.envs.observations import discriminator_frame_layout, discriminator_observation_from_state
from unimax.motion.motion_lib import MotionLib

# DeepMimic's (weight, scale) per term: pose, joint velocity, key bodies (its end effectors), root (its centre of mass)
TERMS: dict[str, tuple[float, float]] = {"pose": (0.65, 2.0), "vel": (0.10, 0.1), "key": (0.15, 40.0), "root": (0.10, 10.0)}


def tracking_errors(character: Character, frames: Tensor, reference: Tensor) -> dict[str, Tensor]:
    """(N,) squared errors e_pose, e_vel, e_key, e_root of frames against reference frames."""
    parts = discriminator_frame_layout(character)
    width = parts["key"].stop
    if frames.shape[-1] != width or reference.shape != frames.shape:
        raise ValueError(f"frames must be (N, {width}) like the reference, got {tuple(frames.shape)} and {tuple(reference.shape)}")
    sq = (frames - reference).square()

    def total(name: str) -> Tensor:
        return sq[:, parts[name]].sum(dim=-1)

    return {
        "pose": 0.5 * total("joints"),
        "vel": total("dof_vel"),
        "key": total("key"),
        "root": total("height") + 0.5 * total("root_rot") + 0.1 * (total("root_vel") + total("root_ang_vel")),
    }


class TrackingReward:
    """r_track for batches of (simulated frame, clip, motion time, conditioned on the center?)."""

    def __init__(self, lib: MotionLib, character: Character, sharpness: float = 1.0) -> None:
        if sharpness <= 0.0:
            raise ValueError(f"tracking sharpness must be positive, got {sharpness}")
        self.lib, self.character, self.sharpness = lib, character, float(sharpness)

    def reference(self, clips: Tensor, times: Tensor) -> Tensor:
        """(N, D) the clip's frame at each time (clamped into the clip)."""
        t = torch.minimum(times.to(torch.float64).clamp(min=0.0), self.lib.durations[clips])
        return discriminator_observation_from_state(self.character, self.lib.state(clips, t)).to(torch.float32)

    def terms(self, frames: Tensor, clips: Tensor, times: Tensor) -> dict[str, Tensor]:
        """(N,) each term's exp(−k·e), before weighting."""
        errors = tracking_errors(self.character, frames, self.reference(clips.long(), times))
        return {name: torch.exp(-self.sharpness * TERMS[name][1] * e) for name, e in errors.items()}

    def paid(self, clips: Tensor, times: Tensor, on_center: Tensor) -> Tensor:
        """(N,) bool: center-conditioned and the motion time inside the clip."""
        return on_center.bool() & (times.to(torch.float64) <= self.lib.durations[clips.long()])

    def __call__(self, frames: Tensor, clips: Tensor, times: Tensor, on_center: Tensor) -> Tensor:
        """(N,) reward in [0, 1]: 0 for vMF-conditioned environments and after the clip's end."""
        reward = sum(TERMS[name][0] * term for name, term in self.terms(frames, clips.long(), times).items())
        return torch.where(self.paid(clips, times, on_center), reward, torch.zeros_like(reward))

    def travel_velocities(self, frames: Tensor, clips: Tensor, times: Tensor) -> tuple[Tensor, Tensor]:
        """(N, 3) each: the root's heading-frame ground velocity (x, y) and yaw rate, of the frames and of the clip at each time."""
        ref = self.reference(clips.long(), times)
        return travel_components(self.character, frames), travel_components(self.character, ref)

    def mean_travel(self, dt: float) -> Tensor:
        """(clips, 3) each clip's mean heading-frame ground velocity and yaw rate, over its frames every ``dt``
        seconds: what a vMF-conditioned environment, which has no motion time, should travel like."""
        rows = []
        for clip in range(self.lib.num_clips):
            times = torch.arange(0.0, float(self.lib.durations[clip]) + 1e-9, dt, dtype=torch.float64)
            ref = self.reference(torch.full(times.shape, clip, dtype=torch.long), times)
            rows.append(travel_components(self.character, ref).mean(dim=0))
        return torch.stack(rows)

    def travel(self, frames: Tensor, clips: Tensor, times: Tensor, on_center: Tensor, scale: float) -> Tensor:
        """(N,) r_travel in [0, 1] where paid (0 elsewhere), frame by frame."""
        sim, ref = self.travel_velocities(frames, clips, times)
        return torch.where(self.paid(clips, times, on_center), travel_reward(sim, ref, scale), torch.zeros(len(sim)))


def travel_components(character: Character, frames: Tensor) -> Tensor:
    """(N, 3) the heading-frame ground velocity (x, y) and the yaw rate of discriminator frames (N, D)."""
    parts = discriminator_frame_layout(character)
    vel, ang = parts["root_vel"].start, parts["root_ang_vel"].start
    return torch.cat([frames[:, vel:vel + 2], frames[:, ang + 2:ang + 3]], dim=-1)


def travel_reward(sim: Tensor, ref: Tensor, scale: float) -> Tensor:
    """exp(−scale·(‖Δv_xy‖² + Δω_z²)) of (…, 3) velocities (v_x, v_y, ω_z)."""
    return torch.exp(-scale * (sim - ref).square().sum(-1))


class TravelWindow:
    """r_travel on running means of the velocities over the last ``window`` seconds, rollout against clip.

    Frame by frame the yaw rate and the ground velocity swing within every gait cycle, so a gait a
    little out of phase with the clip's is paid ~nothing even when it travels exactly like it
    (docs/EXPERIMENTS.md, "A travel reward, tried as a fine-tune"). A mean over a window matches
    when the travel matches. The mean starts at the first paid step of an episode (an average of
    the steps so far until ``window`` seconds are in, an exponential moving average after) and is
    carried across rollouts, since episodes span them."""

    def __init__(self, num_envs: int, window: float, control_dt: float) -> None:
        if window <= 0.0 or control_dt <= 0.0:
            raise ValueError(f"travel window and control dt must be positive, got {window}, {control_dt}")
        self.min_rate = min(1.0, control_dt / window)
        self.sim, self.ref = torch.zeros(num_envs, 3), torch.zeros(num_envs, 3)
        self.steps = torch.zeros(num_envs)  # paid steps in the running mean (0 = starts afresh)

    def __call__(self, sim: Tensor, ref: Tensor, paid: Tensor, dones: Tensor, scale: float) -> Tensor:
        """(T, N) rewards of a rollout's (T, N, 3) velocities; ``paid`` and ``dones`` (T, N) bool."""
        out = torch.zeros(paid.shape)
        for t in range(paid.shape[0]):
            self.steps = torch.where(paid[t], self.steps + 1.0, torch.zeros_like(self.steps))
            rate = torch.clamp(1.0 / self.steps.clamp(min=1.0), min=self.min_rate)[:, None]
            self.sim = self.sim + rate * (sim[t] - self.sim)
            self.ref = self.ref + rate * (ref[t] - self.ref)
            out[t] = torch.where(paid[t], travel_reward(self.sim, self.ref, scale), out[t])
            self.steps = torch.where(dones[t], torch.zeros_like(self.steps), self.steps)  # the next step is a new episode
        return out
