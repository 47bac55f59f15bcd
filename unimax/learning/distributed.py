"""Data-parallel training over processes with ``torch.distributed`` (gloo on CPU, nccl on GPU).

Launch with ``torchrun --nproc_per_node=K -m unimax.cli train ...``. Every process runs
its own environments with its own seed; networks start from rank 0's weights and stay
identical because every gradient is averaged over the processes before the optimizer
step, and running normalizers merge the statistics of all processes' batches.
"""

from __future__ import annotations

import os

import torch
import torch.distributed as dist
from torch import nn


def world_size() -> int:
    return dist.get_world_size() if dist.is_available() and dist.is_initialized() else 1


def rank() -> int:
    return dist.get_rank() if dist.is_available() and dist.is_initialized() else 0


def init_from_environment() -> bool:
    """Join the process group torchrun describes in the environment; False when not launched so."""
    if int(os.environ.get("WORLD_SIZE", "1")) <= 1 or (dist.is_available() and dist.is_initialized()):
        return world_size() > 1
    # collectives go by the tensor's device: the networks follow the environments (nccl on a GPU),
    # while the stop flags and logged means are CPU tensors, which nccl alone cannot reduce (gloo)
    backend = "cpu:gloo,cuda:nccl" if torch.cuda.is_available() else "gloo"
    dist.init_process_group(backend=backend)
    return True


def barrier() -> None:
    """Wait for every process (a no-op in a single process)."""
    if world_size() > 1:
        dist.barrier()


def shutdown() -> None:
    """Leave the process group (after a barrier), so no rank exits while gloo's threads still run."""
    if dist.is_available() and dist.is_initialized():
        dist.barrier()
        dist.destroy_process_group()


def all_agree(flag: bool) -> bool:
    """True only when ``flag`` is true in every process: the decision to go on that all of them
    take together (a process that stopped alone would leave the others waiting in an all-reduce)."""
    if world_size() == 1:
        return flag
    t = torch.tensor([1 if flag else 0], dtype=torch.int32)
    dist.all_reduce(t, op=dist.ReduceOp.MIN)
    return bool(t.item())


def mean_over_processes(value: float) -> float:
    """The mean of a scalar over the processes (itself in a single process)."""
    if world_size() == 1:
        return value
    t = torch.tensor([value], dtype=torch.float64)
    dist.all_reduce(t)
    return float(t.item()) / world_size()


def broadcast_module(module: nn.Module, src: int = 0) -> None:
    """Copy rank ``src``'s parameters and buffers to every process."""
    if world_size() == 1:
        return
    with torch.no_grad():
        for tensor in list(module.parameters()) + list(module.buffers()):
            dist.broadcast(tensor.data, src)


def average_gradients(module: nn.Module) -> None:
    """Register hooks that replace each parameter's gradient by its mean over the processes."""
    if world_size() == 1:
        return
    n = float(world_size())

    def hook(grad: torch.Tensor) -> torch.Tensor:
        grad = grad.clone()
        dist.all_reduce(grad)
        return grad / n

    for p in module.parameters():
        if p.requires_grad:
            p.register_hook(hook)


def global_moments(mean: torch.Tensor, var: torch.Tensor, count: int) -> tuple[torch.Tensor, torch.Tensor, int]:
    """Mean, (biased) variance and count of the union of every process's batch."""
    if world_size() == 1:
        return mean, var, count
    stats = torch.cat([torch.tensor([float(count)], dtype=torch.float64, device=mean.device), count * mean.reshape(-1), count * (var + mean.square()).reshape(-1)])
    dist.all_reduce(stats)
    total = stats[0]
    d = mean.numel()
    g_mean = (stats[1 : 1 + d] / total).reshape(mean.shape)
    g_var = (stats[1 + d :] / total).reshape(mean.shape) - g_mean.square()
    return g_mean, g_var.clamp(min=0.0), int(total.item())


def all_equal(module: nn.Module) -> bool:
    """True when every process holds bit-identical parameters and buffers (a test helper)."""
    if world_size() == 1:
        return True
    flat = torch.cat([t.detach().reshape(-1).to(torch.float64) for t in list(module.parameters()) + list(module.buffers())])
    gathered = [torch.empty_like(flat) for _ in range(world_size())]
    dist.all_gather(gathered, flat)
    return all(torch.equal(gathered[0], g) for g in gathered[1:])
