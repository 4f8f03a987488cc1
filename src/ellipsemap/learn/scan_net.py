"""The one-pass detector: one fully convolutional net over the whole scan, every ellipse at once.

The per-segment CNNs run once per segmented object, over all beams, and segmentation decides
what an object is. This net instead reads the whole scan once and says, for every beam, how
likely its return lies on an ellipse (objectness) and which ellipse that is, relative to the
beam (the way person detectors on 2D laser vote from every return). The runtime groups the
beams' votes into objects (:mod:`ellipsemap.grouping`), so two objects that touch are
two clusters of votes even when their returns are one contiguous run.

Input (inside the graph, raw ranges ``(batch, n_beams)``, NaN = miss): per beam, whether it
returned, its range over ``range_max``, and the range steps to its two neighbours (clipped to
``step_clip`` m, 0 next to a miss), so the net sees edges and depth order without learning
them from absolute ranges.

Backbone: a 1D U-Net. One stage of two k3 convs (batch norm, ReLU) per entry of ``channels``,
each but the first at stride 2 (1081 -> 541 -> 271 -> 136 -> 68 -> 34 beams with six entries:
a receptive field of hundreds of beams, a near object's width), then nearest upsampling with
the skip at each level back to every beam. Cost is fixed per scan: it does not grow with the objects in view.

For ONNX Runtime the net is exported as a plane (:func:`as_plane`): the same weights as 1 x k 2D
convs over ``(batch, channels, 1, beams)``. Its integer convs run channels-last, and a rank-3
upsampling cannot: the graph would change layout before and after each of them and each skip.

Per-beam output ``(z0, z1, u, a, b)`` in the beam's polar frame, bearing ``phi`` and range
``r``: the centre is ``(r + z0) e_phi + z1 n_phi``, and ``(u, a, b)`` is the log-shape of
:func:`ellipsemap.learn.models.shape_to_ellipse` with psi relative to ``phi``. A return's own
ellipse is then a local quantity (tens of centimetres from it, turned with it), the same at
every bearing, which a convolution shares across beams.
"""

from __future__ import annotations

import math

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from ellipsemap.learn.models import LOG_RADIUS_MAX, bearing
from ellipsemap.sensor import LidarGeometry


def _block(c_in: int, c_out: int, stride: int) -> nn.Sequential:
    return nn.Sequential(
        nn.Conv1d(c_in, c_out, 3, stride=stride, padding=1, bias=False),
        nn.BatchNorm1d(c_out),
        nn.ReLU(inplace=True),
        nn.Conv1d(c_out, c_out, 3, padding=1, bias=False),
        nn.BatchNorm1d(c_out),
        nn.ReLU(inplace=True),
    )


def _merge(c_in: int, c_out: int) -> nn.Sequential:
    return nn.Sequential(
        nn.Conv1d(c_in, c_out, 3, padding=1, bias=False), nn.BatchNorm1d(c_out), nn.ReLU(inplace=True)
    )


N_FEATURES = 4  # returned, range / range_max, step to the previous beam, step to the next


class ScanNet(nn.Module):
    """``ranges (B, n_beams)`` -> ``(objectness logit (B, n_beams), ellipse (B, n_beams, 5))``;
    each beam's ellipse ``[tx, ty, psi, rx, ry]`` in the sensor frame."""

    def __init__(
        self,
        geometry: LidarGeometry,
        channels=(16, 24, 32, 48, 64, 96),
        step_clip: float = 0.5,
        radius_init: float = 0.2,
    ):
        super().__init__()
        self.geometry = geometry
        self.channels = tuple(int(c) for c in channels)
        self.step_clip = float(step_clip)
        phi = torch.tensor(np.asarray(geometry.angles), dtype=torch.float32)
        self.register_buffer("phi", phi, persistent=False)
        self.register_buffer("cos_phi", torch.cos(phi), persistent=False)
        self.register_buffer("sin_phi", torch.sin(phi), persistent=False)
        c = self.channels
        # beams per level: a k3 conv at stride 2 and padding 1 halves them, rounding up
        lengths = [geometry.n_beams]
        for _ in c[1:]:
            lengths.append((lengths[-1] - 1) // 2 + 1)
        self.lengths = tuple(lengths)
        self.down = nn.ModuleList(
            [_block(N_FEATURES, c[0], 1)] + [_block(c[i - 1], c[i], 2) for i in range(1, len(c))]
        )
        self.up = nn.ModuleList([_merge(c[i] + c[i - 1], c[i - 1]) for i in range(len(c) - 1, 0, -1)])
        self.head = nn.Conv1d(c[0], 6, 1)
        with torch.no_grad():  # an untrained net: few objects, radii of a typical object
            self.head.bias.zero_()
            self.head.bias[0] = -2.0
            self.head.bias[3] = math.log(radius_init)
        for m in self.modules():
            if isinstance(m, nn.Conv1d) and m is not self.head:
                nn.init.kaiming_normal_(m.weight, nonlinearity="relu")

    def features(self, ranges):
        """``(B, N_FEATURES, n_beams)`` of raw ranges, and the returns' mask and ranges."""
        hit = torch.isfinite(ranges) & (ranges > 0)
        r = torch.where(hit, ranges, 0.0)
        both = hit[:, 1:] & hit[:, :-1]
        step = torch.where(both, r[:, 1:] - r[:, :-1], 0.0)
        step = torch.clamp(step, -self.step_clip, self.step_clip) / self.step_clip
        prev = F.pad(step, (1, 0))  # r_i - r_{i-1}, 0 before the first beam
        nxt = F.pad(step, (0, 1))  # r_{i+1} - r_i, 0 after the last
        x = torch.stack([hit.to(r.dtype), r / self.geometry.range_max, prev, nxt], dim=1)
        return x, hit, r

    plane = False  # as_plane: the beams on the last of four axes, (B, C, 1, n_beams)

    def forward(self, ranges):
        x, _, r = self.features(ranges)
        if self.plane:
            x = x.unsqueeze(2)
        up = (1.0, 2.0) if self.plane else 2.0
        skips = []
        for block in self.down:
            x = block(x)
            skips.append(x)
        x = skips.pop()
        for merge, n in zip(self.up, reversed(self.lengths[:-1])):
            # the level's length is fixed by the beams: a constant, not a shape read in the graph
            x = F.interpolate(x, scale_factor=up, mode="nearest")[..., :n]
            x = merge(torch.cat([x, skips.pop()], dim=1))
        out = self.head(x)  # (B, 6, n_beams): logit, z0, z1, then the log shape (u, a, b)
        if self.plane:
            out = out.squeeze(2)
        if out.dtype not in (torch.float32, torch.float64):
            out = out.float()  # under bf16 autocast: the geometry in float32, as shape_to_ellipse
        out = out.to(r.dtype)
        # shape_to_ellipse on the channel axis (no transposes in the exported graph)
        u, a, b = out[:, 3:4], out[:, 4:5], out[:, 5:6]
        d = torch.sqrt(a * a + b * b + 1e-12)
        psi = 0.5 * bearing(b, a) + self.phi.to(r.dtype)
        log_r = torch.clamp(torch.cat([u + d, u - d], dim=1), max=LOG_RADIUS_MAX)
        along = r.unsqueeze(1) + out[:, 1:2]
        z1 = out[:, 2:3]
        cos_phi, sin_phi = self.cos_phi.to(r.dtype), self.sin_phi.to(r.dtype)
        tx = along * cos_phi - z1 * sin_phi
        ty = along * sin_phi + z1 * cos_phi
        ellipse = torch.cat([tx, ty, psi, torch.exp(log_r)], dim=1).transpose(1, 2)
        return out[:, 0], ellipse


def as_plane(net: ScanNet) -> ScanNet:
    """A copy of ``net`` over ``(B, C, 1, n_beams)``: each k-tap conv a 1 x k 2D conv and each batch
    norm a 2D one, with the same weights and statistics, so it computes what ``net`` computes."""
    import copy

    plane = copy.deepcopy(net)

    def swap(module):
        for name, m in module.named_children():
            like = {"device": m.weight.device, "dtype": m.weight.dtype} if hasattr(m, "weight") else {}
            if isinstance(m, nn.Conv1d):
                plain = m.dilation == (1,) and m.groups == 1 and m.padding_mode == "zeros"
                if not plain or isinstance(m.padding, str):
                    raise ValueError(f"as_plane: {name} ({m}) is not a plain strided conv; add its 2D form")
                conv = nn.Conv2d(
                    m.in_channels,
                    m.out_channels,
                    (1, m.kernel_size[0]),
                    stride=(1, m.stride[0]),
                    padding=(0, m.padding[0]),
                    bias=m.bias is not None,
                    **like,
                )
                with torch.no_grad():
                    conv.weight.copy_(m.weight.unsqueeze(2))
                    if m.bias is not None:
                        conv.bias.copy_(m.bias)
                setattr(module, name, conv)
            elif isinstance(m, nn.BatchNorm1d):
                if not (m.affine and m.track_running_stats):
                    raise ValueError(f"as_plane: {name} ({m}) has no affine weights or running statistics")
                bn = nn.BatchNorm2d(m.num_features, eps=m.eps, momentum=m.momentum, **like)
                bn.load_state_dict(m.state_dict())  # into bn's own tensors: made with m's dtype and device
                setattr(module, name, bn)
            else:
                swap(m)

    swap(plane)
    plane.plane = True
    return plane.train(net.training)


def macs_of(net: ScanNet) -> int:
    """Multiply-accumulates of one scan through the convolutions (the net's whole cost)."""
    total = 0

    def hook(m, inputs, output):
        nonlocal total
        total += output.numel() // output.shape[0] * m.in_channels // m.groups * m.kernel_size[0]

    handles = [m.register_forward_hook(hook) for m in net.modules() if isinstance(m, torch.nn.Conv1d)]
    was = net.training
    net.eval()
    with torch.no_grad():
        net(torch.full((1, net.geometry.n_beams), 5.0))
    net.train(was)
    for h in handles:
        h.remove()
    return int(total)


def build_scan_net(geometry: LidarGeometry, net_cfg) -> ScanNet:
    """The net of the ``scan_net`` config group's ``net`` node."""
    return ScanNet(
        geometry,
        channels=tuple(net_cfg["channels"]),
        step_clip=float(net_cfg["step_clip"]),
        radius_init=float(net_cfg["radius_init"]),
    )
