"""Training targets for the CenterNet head and its loss (focal heat map + IoU box loss)."""

from __future__ import annotations

import math

import numpy as np
import torch
from torch.nn import functional as F


def encode(boxes: np.ndarray, out_h: int, out_w: int, stride: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """xyxy pixel boxes -> heat (1, h, w), box targets (4, h, w) as xyxy pixels, box weights (1, h, w).

    The heat map is 1 at the cell holding each box centre, with a Gaussian around it whose width grows
    with the box; the box is regressed from the centre cell and its 3x3 ring, so a peak landing one
    cell off still decodes the right box.
    """
    heat = np.zeros((out_h, out_w), np.float32)
    box_t = np.zeros((4, out_h, out_w), np.float32)
    weight = np.zeros((out_h, out_w), np.float32)
    ys, xs = np.mgrid[0:out_h, 0:out_w]
    for x0, y0, x1, y1 in np.asarray(boxes, dtype=np.float64).reshape(-1, 4):
        bw, bh = x1 - x0, y1 - y0
        if bw <= 0 or bh <= 0:
            continue
        cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
        j, i = min(int(cx / stride), out_w - 1), min(int(cy / stride), out_h - 1)
        sigma = max(0.5, 0.12 * math.sqrt(bw * bh) / stride)
        g = np.exp(-((xs - j) ** 2 + (ys - i) ** 2) / (2 * sigma * sigma)).astype(np.float32)
        np.maximum(heat, g, out=heat)
        # the box is regressed at the centre cell and its 3x3 ring only: a peak lands there, and a
        # wider region asked the small head for offsets of several cells (measured: slower to fit)
        w_obj = np.zeros((out_h, out_w), np.float32)
        w_obj[max(i - 1, 0) : i + 2, max(j - 1, 0) : j + 2] = 0.5
        w_obj[i, j] = 1.0
        take = w_obj > weight  # a cell belongs to the box that weighs most there
        weight[take] = w_obj[take]
        for k, v in enumerate((x0, y0, x1, y1)):
            box_t[k][take] = v
    return heat[None], box_t, weight[None]


def decode_boxes(out: torch.Tensor, stride: int) -> torch.Tensor:
    """(N, 5, h, w) raw -> (N, 4, h, w) xyxy pixel boxes predicted at every cell."""
    n, _, h, w = out.shape
    jj = torch.arange(w, dtype=out.dtype).view(1, 1, w)
    ii = torch.arange(h, dtype=out.dtype).view(1, h, 1)
    cx = (jj + out[:, 1]) * stride
    cy = (ii + out[:, 2]) * stride
    bw = stride * torch.exp(out[:, 3].clamp(-8, 8))
    bh = stride * torch.exp(out[:, 4].clamp(-8, 8))
    return torch.stack([cx - bw / 2, cy - bh / 2, cx + bw / 2, cy + bh / 2], dim=1)


def focal_loss(logits: torch.Tensor, heat: torch.Tensor, alpha: float = 2.0, beta: float = 4.0) -> torch.Tensor:
    """CenterNet's penalty-reduced focal loss, summed over cells and divided by the number of centres."""
    p = torch.sigmoid(logits)
    pos = heat.eq(1.0).float()
    log_p = F.logsigmoid(logits)
    log_1mp = F.logsigmoid(-logits)
    pos_loss = -(log_p * (1 - p) ** alpha * pos).sum()
    neg_loss = -(log_1mp * p**alpha * (1 - heat) ** beta * (1 - pos)).sum()
    return (pos_loss + neg_loss) / pos.sum().clamp(min=1.0)


def giou_loss(pred: torch.Tensor, target: torch.Tensor, weight: torch.Tensor) -> torch.Tensor:
    """Weighted 1 - GIoU between (N, 4, h, w) xyxy maps, over cells with weight > 0."""
    m = weight[:, 0] > 0
    if not bool(m.any()):
        return pred.sum() * 0.0
    p = pred.permute(0, 2, 3, 1)[m]
    t = target.permute(0, 2, 3, 1)[m]
    wgt = weight[:, 0][m]
    ix0, iy0 = torch.maximum(p[:, 0], t[:, 0]), torch.maximum(p[:, 1], t[:, 1])
    ix1, iy1 = torch.minimum(p[:, 2], t[:, 2]), torch.minimum(p[:, 3], t[:, 3])
    inter = (ix1 - ix0).clamp(min=0) * (iy1 - iy0).clamp(min=0)
    ap = (p[:, 2] - p[:, 0]) * (p[:, 3] - p[:, 1])
    at = (t[:, 2] - t[:, 0]) * (t[:, 3] - t[:, 1])
    union = ap + at - inter
    iou = inter / union.clamp(min=1e-6)
    ex0, ey0 = torch.minimum(p[:, 0], t[:, 0]), torch.minimum(p[:, 1], t[:, 1])
    ex1, ey1 = torch.maximum(p[:, 2], t[:, 2]), torch.maximum(p[:, 3], t[:, 3])
    enclose = ((ex1 - ex0) * (ey1 - ey0)).clamp(min=1e-6)
    giou = iou - (enclose - union) / enclose
    return ((1 - giou) * wgt).sum() / wgt.sum().clamp(min=1e-6)


def l1_loss(out: torch.Tensor, target: torch.Tensor, weight: torch.Tensor, stride: int) -> torch.Tensor:
    """CenterNet's direct L1 on (offset x, offset y, log w, log h) at the weighted cells: steady gradients
    for the size head from the first step (GIoU's are weak while the boxes barely overlap)."""
    m = weight[:, 0] > 0
    if not bool(m.any()):
        return out.sum() * 0.0
    n, _, h, w = out.shape
    jj = torch.arange(w, dtype=out.dtype).view(1, 1, w).expand(n, h, w)
    ii = torch.arange(h, dtype=out.dtype).view(1, h, 1).expand(n, h, w)
    x0, y0, x1, y1 = target[:, 0], target[:, 1], target[:, 2], target[:, 3]
    t = torch.stack([(x0 + x1) / (2 * stride) - jj, (y0 + y1) / (2 * stride) - ii,
                     torch.log((x1 - x0).clamp(min=0.25) / stride), torch.log((y1 - y0).clamp(min=0.25) / stride)], 1)
    p = out[:, 1:5].permute(0, 2, 3, 1)[m]
    t = t.permute(0, 2, 3, 1)[m]
    wgt = weight[:, 0][m]
    return ((p - t).abs().sum(dim=1) * wgt).sum() / wgt.sum().clamp(min=1e-6)
