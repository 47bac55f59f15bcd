"""Export trained networks for engines that run without Python's torch.

``unimax export MODEL --format onnx`` writes the networks as ONNX files and one JSON
sidecar that says everything else an engine needs (observation layout, action → PD
target rule, skill centers, the progress clock). The modules split along one line:

- export side (torch): :mod:`.onnx_graph`, :mod:`.controller`, :mod:`.encoder`,
  :mod:`.sidecar`, :mod:`.onnx_export`, :mod:`.parity`;
- run side (numpy, onnxruntime, mujoco; never torch): :mod:`.numpy_observation`,
  :mod:`.runtime`. They are what ``examples/onnx_controller.py`` uses, and this file
  imports nothing so that importing them never pulls torch in.
"""
