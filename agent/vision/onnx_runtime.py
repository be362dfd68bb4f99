"""ONNX Runtime for the detectors: which backend "auto" means, and a CPU forward pass on a model file.

Measured by bench/bench_detector.py: the shipped net through ONNX Runtime on one thread is ~1.7x
faster than through OpenCV DNN (agent/vision/MODEL_CARD.md, "Speed").
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np


def have_onnxruntime() -> bool:
    try:
        import onnxruntime  # noqa: F401
    except ImportError:
        return False
    return True


def resolve_backend(backend: str) -> str:
    """``"auto"``: "onnxruntime" when it is installed, else "opencv"; any other name as given."""
    if backend != "auto":
        return backend
    return "onnxruntime" if have_onnxruntime() else "opencv"


def ort_forward(path: Path, threads: int = 1, symbolic_hw: bool = True) -> Callable[[np.ndarray], np.ndarray]:
    """``forward(blob) -> the model's first output`` through an ONNX Runtime CPU session; with
    ``symbolic_hw`` the input's height and width are made symbolic first (an export fixes them at
    the training size; a fully convolutional net then serves any input size)."""
    import onnx
    import onnxruntime as ort

    if threads < 1:
        raise ValueError(f"threads must be >= 1, got {threads}")
    model = onnx.load(str(path))
    for value in list(model.graph.input) + list(model.graph.output) if symbolic_hw else []:
        dims = value.type.tensor_type.shape.dim
        if len(dims) == 4:
            dims[2].dim_param, dims[3].dim_param = "height", "width"
    options = ort.SessionOptions()
    options.intra_op_num_threads = threads  # one core by default: the SITL and the agent share the rest
    options.inter_op_num_threads = 1
    options.log_severity_level = 3
    session = ort.InferenceSession(model.SerializeToString(), options, providers=["CPUExecutionProvider"])
    input_name = session.get_inputs()[0].name

    def forward(blob: np.ndarray) -> np.ndarray:
        return session.run(None, {input_name: blob})[0]

    return forward
