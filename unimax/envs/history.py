"""A per-environment history of the last H frames, readable as a view without copying.

Every frame is written twice, at ring position ``p`` and ``p + H`` of a ``2H`` buffer,
and the pointer moves backwards; the H newest frames are then always the contiguous
slice ``[p, p + H)``, newest first. Pushing a frame costs two row writes instead of
shifting the whole history (ASE's approach, which copies N x H x D every step).
"""

from __future__ import annotations

import torch

Tensor = torch.Tensor


class FrameHistory:
    """(N, H, D) history, index 0 = newest frame."""

    def __init__(self, num_envs: int, length: int, frame_size: int, device: torch.device | str = "cpu", dtype: torch.dtype = torch.float32) -> None:
        if length < 1:
            raise ValueError(f"history length must be >= 1, got {length}")
        self.length = int(length)
        self._buf = torch.zeros(num_envs, 2 * self.length, frame_size, dtype=dtype, device=device)
        self._p = 0

    def push(self, frame: Tensor) -> None:
        """Append the newest frame (N, D) of every environment."""
        h = self.length
        self._p = (self._p - 1) % h
        self._buf[:, self._p] = frame
        self._buf[:, self._p + h] = frame

    def set_newest(self, env_ids: Tensor, frames: Tensor) -> None:
        """Overwrite the newest frame (n, D) of ``env_ids``."""
        self._buf[env_ids, self._p] = frames
        self._buf[env_ids, self._p + self.length] = frames

    def fill(self, env_ids: Tensor, frames: Tensor) -> None:
        """Replace the whole history of ``env_ids`` with ``frames`` (n, H, D), newest first."""
        if frames.shape[1] != self.length:
            raise ValueError(f"expected {self.length} frames per environment, got {frames.shape[1]}")
        pos = (self._p + torch.arange(self.length, device=self._buf.device)) % self.length
        rows = env_ids.reshape(-1, 1)
        self._buf[rows, pos.unsqueeze(0)] = frames
        self._buf[rows, pos.unsqueeze(0) + self.length] = frames

    def state_dict(self) -> dict[str, Tensor | int]:
        """The frames, newest first (N, H, D): independent of where the ring pointer happens to be."""
        return {"frames": self.view().clone()}

    def load_state_dict(self, state: dict[str, Tensor | int]) -> None:
        frames = torch.as_tensor(state["frames"])
        expected = (self._buf.shape[0], self.length, self._buf.shape[2])
        if tuple(frames.shape) != expected:
            raise ValueError(f"history state has frames of shape {tuple(frames.shape)}, this history holds {expected}")
        self._p = 0
        self._buf[:, : self.length] = frames.to(self._buf)
        self._buf[:, self.length :] = frames.to(self._buf)

    def view(self) -> Tensor:
        """(N, H, D), newest first; a view that the next push or fill changes."""
        return self._buf[:, self._p : self._p + self.length]
