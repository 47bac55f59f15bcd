"""The low-level controller as one ONNX graph: raw observation, z and progress clock → PD targets.

What is in the graph is everything that is a constant of the checkpoint and must be
computed exactly as in training: the observation normalizer (mean, std, clip), the
motion-progress encoding φ (the stage from the clock, its mask, a table of PE rows,
added in normalized or raw space as the run chose), z's input scale, the actor MLP, the
clamp of the action to [-1, 1] and ASE's PD-target rule. An engine that rebuilt any of
them from the sidecar could get one silently wrong; the graph cannot. What stays outside
is what belongs to the engine's loop: the observation itself (a function of its
simulator's state, see :mod:`unimax.export.numpy_observation`), the clock (seconds since
the clip's start, the clip's duration, whether z is a center u_i), and the choice of z.

Inputs: ``obs`` (N, O) float32, ``z`` (N, d) float32 and, when the run used progress
encoding, ``clip_time`` (N,) float64 s, ``clip_duration`` (N,) float64 s, ``use_progress``
(N,) bool. Outputs: ``action_mean`` (N, A) (the Gaussian's mean, for sampled actions with
the sidecar's ``log_std``), ``action`` (its clamp to [-1, 1], what the evaluator uses) and
``pd_target`` (N, A) radians, the position servos' set points.
"""

from __future__ import annotations

import numpy as np
import onnx
import torch

from unimax.eval.loading import CheckpointPolicy
from unimax.export.onnx_graph import GraphBuilder, clip, module
from unimax.learning.progress_encoding import TIME_TOLERANCE, ProgressEncodingTable

BATCH = "batch"


def progress_table(durations: torch.Tensor, stage_length: float, dim: int) -> np.ndarray:
    """PE(0) … PE(K) (K = ⌊max L / l⌋) as float32 rows: every value φ can take while t < L."""
    return ProgressEncodingTable(durations, stage_length).table(dim).numpy()


def _progress(g: GraphBuilder, table: np.ndarray, stage_length: float) -> str:
    """φ(t) (N, O): PE(⌊(max(t, 0) + tol) / l⌋) where use_progress and max(t, 0) + tol < L, else 0."""
    time = g.input("clip_time", "float64", [BATCH])
    duration = g.input("clip_duration", "float64", [BATCH])
    use = g.input("use_progress", "bool", [BATCH])
    t = g.op("Add", g.op("Max", time, g.const(np.array(0.0), "zero_s")), g.const(np.array(TIME_TOLERANCE), "tolerance"))
    stage = g.op("Cast", g.op("Floor", g.op("Div", t, g.const(np.array(float(stage_length)), "stage_length"))), to=onnx.TensorProto.INT64)
    stage = g.op("Min", stage, g.const(np.array(table.shape[0] - 1, np.int64), "max_stage"))  # rows past L are masked anyway
    active = g.op("Unsqueeze", g.op("And", use, g.op("Less", t, duration)), g.const(np.array([1], np.int64), "axis"))
    pe = g.op("Gather", g.const(table, "pe_table"), stage, axis=0)
    return g.op("Where", active, pe, g.const(np.array(0.0, np.float32), "zero"))


def controller_graph(policy: CheckpointPolicy, pd_offset: np.ndarray, pd_scale: np.ndarray, durations: torch.Tensor | None) -> onnx.ModelProto:
    """The graph of :class:`~unimax.eval.loading.CheckpointPolicy` (deterministic) plus the PD-target rule.

    ``durations`` (n,) are the clips' lengths L in seconds; needed when the run used
    progress encoding, since φ's table ends at the longest clip.
    """
    net = policy.net
    g = GraphBuilder("unimax_controller")
    x = g.input("obs", "float32", [BATCH, net.obs_dim])
    z = g.input("z", "float32", [BATCH, net.latent_dim]) if net.latent_dim else None
    pe = None
    if policy.progress_encoding:
        if durations is None:
            raise ValueError("the controller was trained with motion-progress encoding: its export needs the clips' durations (pass --motions)")
        pe = _progress(g, progress_table(durations, policy.stage_length, net.obs_dim), policy.stage_length)
    if pe is not None and not policy.progress_normalized:
        x = g.op("Add", x, pe)  # normalize(s + φ)
    norm = net.obs_normalizer
    if norm is not None:
        x = g.op("Div", g.op("Sub", x, g.const(norm.mean.to(torch.float32).numpy(), "obs_mean")), g.const(norm.std.to(torch.float32).numpy(), "obs_std"))
        if norm.clip is not None:
            x = clip(g, x, -norm.clip, norm.clip)
    if pe is not None and policy.progress_normalized:
        x = g.op("Add", x, pe)  # normalize(s) + φ
    if z is not None:
        x = g.op("Concat", x, g.op("Mul", z, g.const(np.array(net.latent_scale, np.float32), "latent_scale")), axis=-1)
    mean = module(g, x, net.actor)
    action = clip(g, mean, -1.0, 1.0)
    target = g.op("Add", g.const(np.asarray(pd_offset, np.float32), "pd_offset"), g.op("Mul", g.const(np.asarray(pd_scale, np.float32), "pd_scale"), action))
    a = net.action_dim
    g.output(mean, "action_mean", "float32", [BATCH, a])
    g.output(action, "action", "float32", [BATCH, a])
    g.output(target, "pd_target", "float32", [BATCH, a])
    return g.model("unimax low-level controller: raw policy observation, z and progress clock -> PD targets")
