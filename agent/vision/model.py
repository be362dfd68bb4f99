"""A tiny single-class CenterNet for small intruders: a heatmap + offset + size head at stride 4.

Why this shape: an intruder 15 m away is ~5 px wide at 320x240 / 90 deg, 40 m away ~2 px, so the
head must sit at a fine stride (4) with sub-cell offsets; a stride-16 context path (5x5 depthwise
kernels, top-down sums as in an FPN) lets the same head size a close intruder 150 px wide. Every
block is depthwise-separable with BN + ReLU, so the whole net is ~25 M multiply-adds at 320x240 and
runs well over 200 frames/s on one CPU core.

Output: one tensor (N, 5, H/4, W/4): [heat logit, offset x, offset y, log w, log h] per cell. A cell
(i, j) predicts the box centre at ((j + ox) * 4, (i + oy) * 4) and size (4 e^lw, 4 e^lh) pixels.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import torch
from torch import nn
from torch.nn import functional as F

STRIDE = 4
OUT_CHANNELS = 5  # heat logit, dx, dy, log w, log h


@dataclass(frozen=True)
class NetConfig:
    """Widths of the network; the input size is free (any multiple of 16)."""

    stem: int = 16
    c4: int = 24  # stride 4
    c8: int = 48  # stride 8
    c16: int = 96  # stride 16
    head: int = 24
    s2_blocks: int = 0  # residual blocks at stride 2, right after the stem (fine detail of far intruders)
    s4_blocks: int = 1  # residual blocks at stride 4
    reg_branch: bool = True  # a 3x3 block of its own for offset + size (the box was the hard part)
    heat_prior: float = 0.01  # initial heat probability (focal-loss practice)

    def to_dict(self) -> dict:
        return asdict(self)


class ConvBNReLU(nn.Sequential):
    def __init__(self, cin: int, cout: int, k: int = 3, stride: int = 1, groups: int = 1, dilation: int = 1):
        pad = dilation * (k - 1) // 2
        super().__init__(
            nn.Conv2d(cin, cout, k, stride, pad, dilation=dilation, groups=groups, bias=False),
            nn.BatchNorm2d(cout),
            nn.ReLU(inplace=True),
        )


class DWSep(nn.Sequential):
    """Depthwise k x k then pointwise 1 x 1, each with BN + ReLU."""

    def __init__(self, cin: int, cout: int, stride: int = 1, k: int = 3, dilation: int = 1):
        super().__init__(ConvBNReLU(cin, cin, k, stride, groups=cin, dilation=dilation), ConvBNReLU(cin, cout, 1))


class Residual(nn.Module):
    def __init__(self, block: nn.Module):
        super().__init__()
        self.block = block

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x + self.block(x)


class TinyCenterNet(nn.Module):
    def __init__(self, config: NetConfig | None = None):
        super().__init__()
        c = config or NetConfig()
        self.config = c
        self.stem = ConvBNReLU(3, c.stem, 3, 2)  # /2
        self.s2 = nn.Sequential(*[Residual(DWSep(c.stem, c.stem)) for _ in range(c.s2_blocks)])  # empty: identity
        self.s4 = nn.Sequential(DWSep(c.stem, c.c4, 2), *[Residual(DWSep(c.c4, c.c4)) for _ in range(c.s4_blocks)])  # /4
        self.s8 = nn.Sequential(DWSep(c.c4, c.c8, 2), Residual(DWSep(c.c8, c.c8)))  # /8
        self.s16 = nn.Sequential(
            DWSep(c.c8, c.c16, 2), Residual(DWSep(c.c16, c.c16, k=5)), Residual(DWSep(c.c16, c.c16, k=5, dilation=2))
        )  # /16, receptive field ~ 250 px for close intruders
        self.lat16 = ConvBNReLU(c.c16, c.head, 1)
        self.lat8 = ConvBNReLU(c.c8, c.head, 1)
        self.lat4 = ConvBNReLU(c.c4, c.head, 1)
        self.td8 = DWSep(c.head, c.head)
        self.td4 = DWSep(c.head, c.head)
        if c.reg_branch:
            self.reg = DWSep(c.head, c.head)
            self.heat_out = nn.Conv2d(c.head, 1, 1)
            self.reg_out = nn.Conv2d(c.head, OUT_CHANNELS - 1, 1)
        else:
            self.out = nn.Conv2d(c.head, OUT_CHANNELS, 1)
        self._init_head(c.heat_prior)

    def _init_head(self, prior: float) -> None:
        heat_bias = float(torch.logit(torch.tensor(prior)))
        reg_bias = torch.tensor([0.5, 0.5, 0.3, 0.3])  # cell centre, ~5 px boxes
        with torch.no_grad():
            if self.config.reg_branch:
                for conv in (self.heat_out, self.reg_out):
                    nn.init.normal_(conv.weight, std=0.01)
                self.heat_out.bias.fill_(heat_bias)
                self.reg_out.bias.copy_(reg_bias)
            else:
                nn.init.normal_(self.out.weight, std=0.01)
                self.out.bias[0] = heat_bias
                self.out.bias[1:5] = reg_bias

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        f4 = self.s4(self.s2(self.stem(x)))
        f8 = self.s8(f4)
        f16 = self.s16(f8)
        p = self.lat16(f16)
        p = self.td8(F.interpolate(p, scale_factor=2.0, mode="nearest") + self.lat8(f8))
        p = self.td4(F.interpolate(p, scale_factor=2.0, mode="nearest") + self.lat4(f4))
        if self.config.reg_branch:
            return torch.cat([self.heat_out(p), self.reg_out(self.reg(p))], dim=1)
        return self.out(p)


def load_widened(model: TinyCenterNet, state: dict[str, torch.Tensor]) -> None:
    """Load a smaller net's weights into ``model`` so that it computes (almost) the same function at first.

    Wider: each old tensor fills the leading channels; the weights from new input channels into old
    output channels are zeroed, so the old channels see exactly what they saw before, while the new
    ones (random init) still get gradients through those zeroed weights and grow in as training goes on.
    Deeper: a residual block the old net lacks starts as a near-identity (its last BatchNorm scaled
    to 0.01, not 0, so that gradients still pass its ReLU) and learns from there."""
    own = model.state_dict()
    added: set[str] = set()
    with torch.no_grad():
        for key, new in own.items():
            if key not in state:
                added.add(key)
                continue
            old = state[key]
            if old.shape == new.shape:
                new.copy_(old)
                continue
            if old.ndim != new.ndim or any(o > n for o, n in zip(old.shape, new.shape)):
                raise ValueError(f"{key}: cannot widen {tuple(old.shape)} to {tuple(new.shape)}")
            new[tuple(slice(0, o) for o in old.shape)] = old
            if new.ndim == 4 and new.shape[1] > 1:  # a full (not depthwise) convolution
                new[: old.shape[0], old.shape[1] :] = 0.0
    unexpected = set(state) - set(own)
    if unexpected:
        raise ValueError(f"cannot load into a shallower net: {sorted(unexpected)[:4]} ...")
    model.load_state_dict(own)
    residual_added = []
    for name, module in model.named_modules():
        if isinstance(module, Residual) and any(k.startswith(name + ".") for k in added):
            last_bn = [m for m in module.modules() if isinstance(m, nn.BatchNorm2d)][-1]
            with torch.no_grad():
                last_bn.weight.fill_(0.01)
                last_bn.bias.zero_()
            residual_added.append(name)
    stray = [k for k in added if not any(k.startswith(r + ".") for r in residual_added)]
    if stray:
        raise ValueError(f"{stray[0]}: not in the old weights and not part of an added residual block")


def fuse_for_inference(model: TinyCenterNet) -> nn.Module:
    """Fold every BatchNorm into its convolution (eval-mode copy): fewer ops for torch inference."""
    import copy

    from torch.nn.utils.fusion import fuse_conv_bn_eval

    fused = copy.deepcopy(model).eval()
    for module in fused.modules():
        if isinstance(module, ConvBNReLU):
            conv, bn = module[0], module[1]
            module[0] = fuse_conv_bn_eval(conv, bn)
            module[1] = nn.Identity()
    return fused


def count_parameters(model: nn.Module) -> int:
    return sum(p.numel() for p in model.parameters())
