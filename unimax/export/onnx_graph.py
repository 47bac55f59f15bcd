"""A small ONNX graph builder, and torch layers written as ONNX nodes.

The graphs are written node by node from the modules' weights rather than traced by
``torch.onnx.export``: the networks are a handful of layer types, the graphs stay
readable (one ONNX node per torch operation, in the same order and dtype, which is what
makes the outputs agree to float rounding), and exporting needs only the ``onnx``
package — no tracer, no ``onnxscript``, nothing that changes with the torch release.
A layer type this module does not know is refused by name.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np
import onnx
from onnx import TensorProto, helper, numpy_helper
from torch import nn

OPSET = 17
_DTYPES = {"float32": TensorProto.FLOAT, "float64": TensorProto.DOUBLE, "int64": TensorProto.INT64, "bool": TensorProto.BOOL}


class GraphBuilder:
    """Nodes, constants, inputs and outputs of one graph, with unique generated names."""

    def __init__(self, name: str) -> None:
        self.name = name
        self.nodes: list[onnx.NodeProto] = []
        self.initializers: list[onnx.TensorProto] = []
        self.inputs: list[onnx.ValueInfoProto] = []
        self.outputs: list[onnx.ValueInfoProto] = []
        self._count = 0

    def _fresh(self, hint: str) -> str:
        self._count += 1
        return f"{hint}_{self._count}"

    def input(self, name: str, dtype: str, shape: Sequence[int | str]) -> str:
        self.inputs.append(helper.make_tensor_value_info(name, _DTYPES[dtype], list(shape)))
        return name

    def output(self, value: str, name: str, dtype: str, shape: Sequence[int | str]) -> None:
        """Expose ``value`` as graph output ``name`` (through an Identity, so any value can be named)."""
        self.nodes.append(helper.make_node("Identity", [value], [name]))
        self.outputs.append(helper.make_tensor_value_info(name, _DTYPES[dtype], list(shape)))

    def const(self, array: np.ndarray, hint: str = "const") -> str:
        name = self._fresh(hint)
        self.initializers.append(numpy_helper.from_array(np.ascontiguousarray(array), name))
        return name

    def op(self, op_type: str, *inputs: str, hint: str = "", **attrs) -> str:
        out = self._fresh(hint or op_type.lower())
        self.nodes.append(helper.make_node(op_type, list(inputs), [out], **attrs))
        return out

    def model(self, doc: str = "") -> onnx.ModelProto:
        graph = helper.make_graph(self.nodes, self.name, self.inputs, self.outputs, self.initializers, doc_string=doc)
        model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", OPSET)], producer_name="unimax")
        model.ir_version = 8  # readable by every onnxruntime since 1.10
        onnx.checker.check_model(model, full_check=True)
        return model


def _weights(t) -> np.ndarray:
    return t.detach().cpu().numpy().astype(np.float32)


def linear(g: GraphBuilder, x: str, layer: nn.Linear) -> str:
    """``x @ W^T + b`` as MatMul and Add: works on (N, F) and (B, T, F) alike, as nn.Linear does."""
    y = g.op("MatMul", x, g.const(_weights(layer.weight).T, "weight"))
    return y if layer.bias is None else g.op("Add", y, g.const(_weights(layer.bias), "bias"))


def module(g: GraphBuilder, x: str, m: nn.Module) -> str:
    """The nodes of ``m`` applied to ``x`` (Sequential, Linear, Conv1d, Identity, ReLU, Tanh, ELU, SiLU)."""
    if isinstance(m, nn.Sequential):
        for child in m:
            x = module(g, x, child)
        return x
    if isinstance(m, nn.Identity):
        return x
    if isinstance(m, nn.Linear):
        return linear(g, x, m)
    if isinstance(m, nn.Conv1d):
        return _conv1d(g, x, m)
    if isinstance(m, nn.ReLU):
        return g.op("Relu", x)
    if isinstance(m, nn.Tanh):
        return g.op("Tanh", x)
    if isinstance(m, nn.ELU):
        return g.op("Elu", x, alpha=float(m.alpha))
    if isinstance(m, nn.SiLU):
        return g.op("Mul", x, g.op("Sigmoid", x))
    raise NotImplementedError(f"ONNX export has no rule for the layer {type(m).__name__}; add one to unimax/export/onnx_graph.py")


def _conv1d(g: GraphBuilder, x: str, m: nn.Conv1d) -> str:
    if m.padding_mode != "zeros" or m.groups != 1 or isinstance(m.padding, str):
        raise NotImplementedError(f"ONNX export supports zero-padded, ungrouped Conv1d with numeric padding; got {m}")
    inputs = [x, g.const(_weights(m.weight), "conv_weight")]
    if m.bias is not None:
        inputs.append(g.const(_weights(m.bias), "conv_bias"))
    (k,), (s,), (p,), (d,) = m.kernel_size, m.stride, m.padding, m.dilation
    return g.op("Conv", *inputs, kernel_shape=[k], strides=[s], pads=[p, p], dilations=[d])


def clip(g: GraphBuilder, x: str, low: float, high: float) -> str:
    """``x.clamp(low, high)`` in float32."""
    return g.op("Clip", x, g.const(np.array(low, np.float32), "low"), g.const(np.array(high, np.float32), "high"))


def l2_normalize(g: GraphBuilder, x: str, eps: float) -> str:
    """``F.normalize(x, dim=-1, eps=eps)``: x / max(‖x‖, eps)."""
    norm = g.op("ReduceL2", x, axes=[-1], keepdims=1)
    return g.op("Div", x, g.op("Max", norm, g.const(np.array(eps, np.float32), "eps")))
