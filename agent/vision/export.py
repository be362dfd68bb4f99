"""Write a trained detector as the files ``CnnDetector`` loads: detector.onnx, .json (sidecar), .pt."""

from __future__ import annotations

import json
import logging
import warnings
from pathlib import Path

import numpy as np
import torch

from agent.vision.model import STRIDE, TinyCenterNet

log = logging.getLogger(__name__)

OPSET = 13  # read by OpenCV DNN 4.x and 5.x; only Conv/Relu/Add/Resize are used


def export_onnx(model: TinyCenterNet, path: Path, width: int, height: int) -> None:
    model = model.eval()
    dummy = torch.zeros(1, 3, height, width)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the TorchScript exporter's deprecation notice
        # dynamo=False: the TorchScript exporter needs no onnxscript and folds BatchNorm into Conv
        torch.onnx.export(model, (dummy,), str(path), dynamo=False, opset_version=OPSET,
                          input_names=["images"], output_names=["centernet"], do_constant_folding=True)


def onnx_torch_max_diff(model: TinyCenterNet, onnx_path: Path, width: int, height: int, seed: int = 0) -> float:
    """Largest absolute difference between torch and OpenCV DNN outputs on a random image."""
    import cv2

    x = torch.from_numpy(np.random.default_rng(seed).random((1, 3, height, width), dtype=np.float32))
    with torch.inference_mode():
        ref = model.eval()(x).numpy()
    net = cv2.dnn.readNetFromONNX(str(onnx_path))
    net.setInput(x.numpy())
    return float(np.abs(net.forward() - ref).max())


def save_detector(model: TinyCenterNet, out_dir: Path, *, width: int, height: int, score_threshold: float,
                  extra: dict | None = None, stem: str = "detector") -> Path:
    """Write ``{stem}.onnx``, ``{stem}.json`` and ``{stem}.pt`` into ``out_dir``; return the ONNX path."""
    out_dir.mkdir(parents=True, exist_ok=True)
    onnx_path = out_dir / f"{stem}.onnx"
    export_onnx(model, onnx_path, width, height)
    diff = onnx_torch_max_diff(model, onnx_path, width, height)
    log.info("exported %s (torch vs OpenCV DNN max |diff| %.2e)", onnx_path, diff)
    info = {"width": width, "height": height, "stride": STRIDE, "score_threshold": score_threshold,
            "net": model.config.to_dict(), "onnx_opset": OPSET, "torch_onnx_max_diff": diff, **(extra or {})}
    (out_dir / f"{stem}.json").write_text(json.dumps(info, indent=2) + "\n")
    torch.save({"net": model.config.to_dict(), "state_dict": model.state_dict()}, out_dir / f"{stem}.pt")
    return onnx_path
