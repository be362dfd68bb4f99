"""``chase detector train`` end to end on a tiny GL-free dataset: runs, exports, is deterministic."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from agent.vision.cnn_detector import CnnDetector
from agent.vision.synthetic import write_dataset
from agent.vision.train import TrainConfig, train


@pytest.fixture(autouse=True, scope="module")
def _one_thread():
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    return write_dataset(tmp_path_factory.mktemp("synth"), 48, seed=5)


def _run(data, out):
    cfg = TrainConfig(data=data, out=out, epochs=2, batch=8, seed=3, crop=(96, 64), full_frame_p=0.2)
    return train(cfg)


@pytest.mark.slow
def test_train_exports_a_loadable_detector_and_is_deterministic(data, tmp_path) -> None:
    s1 = _run(data, tmp_path / "a")
    s2 = _run(data, tmp_path / "b")
    a = torch.load(tmp_path / "a" / "detector.pt", weights_only=True)["state_dict"]
    b = torch.load(tmp_path / "b" / "detector.pt", weights_only=True)["state_dict"]
    for k in a:
        assert torch.equal(a[k], b[k]), k
    assert s1["tuned_threshold"] == s2["tuned_threshold"]
    lines = (tmp_path / "a" / "metrics.jsonl").read_text().splitlines()
    assert len(lines) == 2 and "val_recall" in json.loads(lines[-1])
    det = CnnDetector(tmp_path / "a" / "detector.onnx")
    det.detect(np.zeros((240, 320, 3), np.uint8))
