"""The stage-1 encoder C as an ONNX graph: raw windows of frame features → unit embedding (+ logits).

The input normalization (mean, std, clamp) is part of the graph, as it is part of
:class:`~unimax.encoder.network.WindowEncoder`, so an engine feeds the raw per-frame
features (the sidecar names them and their layout) of the last ``window_frames`` frames.
"""

from __future__ import annotations

import onnx

from unimax.encoder.network import WindowEncoder
from unimax.export.onnx_graph import GraphBuilder, clip, l2_normalize, linear, module

# F.normalize's eps in WindowEncoder.embed_projected
EMBED_EPS = 1e-8


def encoder_graph(model: WindowEncoder) -> onnx.ModelProto:
    """Inputs ``windows`` (B, T, F) float32; outputs ``embedding`` (B, E) and, with a classifier head, ``logits`` (B, n)."""
    g = GraphBuilder("unimax_encoder")
    x = g.input("windows", "float32", ["batch", model.window_frames, model.feature_dim])
    x = g.op("Div", g.op("Sub", x, g.const(model.input_mean.numpy(), "input_mean")), g.const(model.input_std.numpy(), "input_std"))
    x = module(g, clip(g, x, -model.input_clip, model.input_clip), model.frame_proj)
    if model.conv is not None:
        x = module(g, g.op("Transpose", x, perm=[0, 2, 1]), model.conv)
    x = l2_normalize(g, module(g, g.op("Flatten", x, axis=1), model.body), EMBED_EPS)
    g.output(x, "embedding", "float32", ["batch", model.cfg.embedding_dim])
    if model.head is not None:
        g.output(linear(g, x, model.head), "logits", "float32", ["batch", model.head.out_features])
    return g.model("unimax stage-1 encoder: raw frame-feature windows -> unit skill embedding")

