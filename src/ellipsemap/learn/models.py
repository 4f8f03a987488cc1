"""The paper's two 1D CNN ellipse detectors (docs/paper.md "Networks"), the input normaliser and MAC counts.

Both nets map a normalised scan ``(batch, 1, n_beams)`` (or ``(batch, n_beams)``) to one ellipse
``[tx, ty, psi, rx, ry]``. The layer recipes reproduce the paper's trainable parameter counts
exactly for the Hokuyo's 1081 beams; the flatten size follows ``n_beams`` for any other LIDAR.

- AlexNet-like (1,814,105 parameters at 1081 beams): Conv1d k7 valid + ReLU with 50, 50 filters,
  MaxPool 2, 100, 100, MaxPool 2, 100, 100, MaxPool 2 (lengths 1081 -> 1075 -> 1069 -> 534 -> 528
  -> 522 -> 261 -> 255 -> 249 -> 124), flatten 100 * 124 = 12,400, FC 125 + ReLU, FC 5.
- VGG-like (1,846,505 parameters at 1081 beams): twelve Conv1d k3 padding 1 + ReLU with filters
  25, 25, 50, 50, 100, 100, 150, 150, 200, 200, 250, 250 and strides 1, 2 alternating (lengths
  1081 -> 541 -> 271 -> 136 -> 68 -> 34 -> 17), flatten 250 * 17 = 4,250, FC 250 + ReLU,
  FC 250 + ReLU, FC 5.

Heads (the last FC is linear; the paper's and the log-radii heads transform only the radii):
- ``"paper"``: ReLU on ``rx, ry`` (the paper, docs/design.md).
- ``"log_radii"``: ``exp`` on ``rx, ry``, i.e. the net regresses log radii (same parameter count).
- ``"log_shape"``: the last three outputs ``(u, a, b)`` are the matrix logarithm of the ellipse's
  shape, ``log(R diag(rx^2, ry^2) R^T) / 2 = u I + [[a, b], [b, -a]]``: ``u`` the mean log radius
  and ``(a, b) = d (cos 2 psi, sin 2 psi)`` the anisotropy at the doubled angle, ``d = |(a, b)|``
  half the log ratio. So ``rx = exp(u + d)``, ``ry = exp(u - d)`` (``rx >= ry`` always) and
  ``psi = atan2(b, a) / 2``; same parameter count. A scalar psi output cannot follow an
  orientation, a circle (psi = psi + pi), continuously: a net trained on canonical labels
  jumps from +90 to -90 deg somewhere and hedges there, which is the paper's singularity
  (psi MaAE 89.9 deg at psi = +-90). The shape is a continuous function of the ellipse,
  singular only where psi is undefined (a circle, ``d = 0``). Train it with the symmetric loss.

Orientation frame (``psi_frame``, no parameters either way):
- ``"world"``: psi as the head gives it (the paper's: the third output).
- ``"bearing"``: the third output is the orientation relative to the bearing of the predicted
  centre, ``psi = z + atan2(ty, tx)``: what a scan shows of the shape (its outline seen along
  the ray) does not depend on where the object is, so the net need not learn the bearing of
  every beam. The centre is not moved by the psi loss (the bearing is detached).

Output frame (``frame``, no parameters either way):
- ``"sensor"``: the outputs are the ellipse in the sensor frame (the paper's).
- ``"segment"``: the outputs are offsets in the polar frame of the scan's own returns: from the
  anchor at the mean bearing ``phi`` of the returns and the nearest range ``rho``, the centre
  is ``(rho + z0) u + z1 n`` (``u`` along ``phi``, ``n`` across) and psi is the head's plus
  ``phi`` (``z2 + phi``, or ``atan2(b, a) / 2 + phi`` with the log-shape head). The
  net then regresses local quantities (tens of centimetres) instead of the absolute position
  and bearing of every beam, which the flattened features can only learn beam by beam. The
  anchor is a function of the raw ranges, computed inside the graph (:class:`ScanDetector`).
- ``"centred"``: the segment frame, with the input turned (its beams rolled) so that the
  anchor's beam, the beam nearest ``phi``, is the middle one, and ``phi`` that beam's bearing.
  Every object then enters the net at the same place: the flattened features' weights are
  shared by every bearing instead of learnt beam by beam. Exact for one segment (the
  detector's input: misses around it, so the roll wraps misses only).
- ``"scaled"``: the segment frame with every length in units of ``s = SCALED_UNIT rho``, a
  tenth of the nearest range: the centre is ``(rho + s z0) u + s z1 n``, the radii ``s`` times
  the head's, and the input is the depth behind the nearest return divided by ``s``
  (``Normalizer(scaled=True)``). Up to
  the sensor's noise and its beam spacing, a scan of an ellipse ``k`` times larger and ``k`` times
  farther is the same input, so the net need not infer the range from the outline to turn its
  angular width (beams) into metres, which the relative input alone leaves it to do.

Init: ``"default"`` (PyTorch's), ``"kaiming"`` (Kaiming-normal fan-in, ReLU gain, on every conv
and linear weight; zero biases) or ``"glorot"`` (Glorot-uniform weights, zero biases: what
Keras, the paper's framework, does by default).
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

MODEL_NAMES = ("alexnet", "vgg")
HEADS = ("paper", "log_radii", "log_shape")
PSI_FRAMES = ("world", "bearing")
FRAMES = ("sensor", "segment", "centred", "scaled")
MISS = 0.0  # the paper's: a miss (NaN) enters the net as a range of 0
INITS = ("default", "kaiming", "glorot")
NORMS = ("none", "batch")

# Paper recipes: (out_channels, kernel, stride, padding) per conv; "pool" = MaxPool1d(2).
ALEXNET_FEATURES = [
    (50, 7, 1, 0),
    (50, 7, 1, 0),
    "pool",
    (100, 7, 1, 0),
    (100, 7, 1, 0),
    "pool",
    (100, 7, 1, 0),
    (100, 7, 1, 0),
    "pool",
]
ALEXNET_HIDDEN = (125,)
VGG_FILTERS = (25, 25, 50, 50, 100, 100, 150, 150, 200, 200, 250, 250)
VGG_FEATURES = [(c, 3, 1 if i % 2 == 0 else 2, 1) for i, c in enumerate(VGG_FILTERS)]
VGG_HIDDEN = (250, 250)

# The "scaled" frame's unit of length, as a fraction of the nearest range: at 0.1, a radius of
# 0.3 m seen at 3 m is 1 unit, the scale of the other frames' metres (an untrained net's exp(0)).
SCALED_UNIT = 0.1

# Upper bound of the log-radius before exp (e^10 m ~ 22 km): keeps an untrained net finite.
LOG_RADIUS_MAX = 10.0


def nearest_return(ranges):
    """``(hit, rho)``: the returns of each scan (finite and > 0) and its nearest one ``(..., 1)``
    (1e6 m for a scan without returns)."""
    hit = torch.isfinite(ranges) & (ranges > 0)
    rho = torch.where(hit, ranges, torch.full_like(ranges, 1e6)).min(dim=-1, keepdim=True).values
    return hit, rho


class Normalizer(nn.Module):
    """Scan preprocessing inside the graph: misses -> ``miss``, then min-max normalisation.

    ``lo`` and ``hi`` are scalars or per-beam arrays ``(n_beams,)`` computed on the training
    split; ``forward(x) = (x' - lo) / (hi - lo)`` with ``x'`` the scan with every miss (NaN,
    +-inf, or a range <= 0) replaced by ``miss`` metres: 0 (the paper's) or ``hi`` (a miss is
    "far", so an object is a dip in a flat background). A zero span divides by 1 instead.

    ``relative``: ``x'`` is the depth behind the scan's nearest return, ``r - rho``, and a miss
    gives 0 (``x' = lo``); ``scaled`` (with ``relative``): that depth in the ``"scaled"``
    frame's unit, ``(r - rho) / (SCALED_UNIT rho)``. The net then sees the shape at the
    resolution bf16 has near 0 (at 4 m, bf16's 8 significant bits leave steps of 2 cm in an
    absolute range, more than the sensor's noise), and the position comes back through the
    segment frame's anchor (:class:`EllipseNet`).
    """

    def __init__(self, lo, hi, miss=MISS, relative: bool = False, scaled: bool = False):
        super().__init__()
        if scaled and not relative:
            raise ValueError("scaled divides the relative depth by the nearest range: it needs relative=True")
        self.register_buffer("lo", torch.as_tensor(np.asarray(lo), dtype=torch.float32).clone())
        self.register_buffer("hi", torch.as_tensor(np.asarray(hi), dtype=torch.float32).clone())
        self.register_buffer("miss", torch.as_tensor(float(miss), dtype=torch.float32))
        self.relative, self.scaled = bool(relative), bool(scaled)

    def forward(self, x):
        if self.relative:
            hit, rho = nearest_return(x)
            depth = (x - rho) / (SCALED_UNIT * rho) if self.scaled else x - rho
            x = torch.where(hit, depth, self.lo.to(x.dtype).expand_as(x))
        else:
            x = torch.where(torch.isfinite(x) & (x > 0), x, self.miss.to(x.dtype))
        span = self.hi - self.lo
        span = torch.where(span > 0, span, torch.ones_like(span))
        return (x - self.lo) / span

    def extra_repr(self):
        return f"relative={self.relative}, scaled={self.scaled}"


def bearing(y, x):
    """``atan2(y, x)`` from Atan and Where (ONNX has no Atan2; the legacy exporter's is the same)."""
    safe_x = torch.where(x == 0, torch.full_like(x, 1e-12), x)
    base = torch.atan(y / safe_x)
    turn = torch.where(y >= 0, torch.full_like(x, torch.pi), torch.full_like(x, -torch.pi))
    return torch.where(x < 0, base + turn, base)


def shape_to_ellipse(shape):
    """``(psi, [rx, ry])`` of the ``"log_shape"`` head's ``(u, a, b)`` ``(..., 3)`` (module docstring):
    ``psi = atan2(b, a) / 2`` in ``(-pi/2, pi/2]``, ``rx, ry = exp(u +- |(a, b)|)``."""
    if shape.dtype not in (torch.float32, torch.float64):
        shape = shape.float()  # under bf16 autocast: atan, sqrt and exp in float32 (the
        # inputs keep their bf16 rounding)
    u, a, b = shape.unbind(-1)
    d = torch.sqrt(a * a + b * b + 1e-12)  # the epsilon keeps d's gradient finite at a circle (psi's
    # grows as 1 / d there: no clipping yet)
    psi = 0.5 * bearing(b, a)
    log_r = torch.stack([u + d, u - d], dim=-1)
    return psi.unsqueeze(-1), torch.exp(torch.clamp(log_r, max=LOG_RADIUS_MAX))


class RadiusHead(nn.Module):
    """``[tx, ty, psi]`` linear, ``[rx, ry]`` through ReLU (``"paper"``) or exp (``"log_radii"``),
    or ``psi, rx, ry`` from the log shape (``"log_shape"``, :func:`shape_to_ellipse`); psi as is
    (``psi_frame="world"``) or relative to the centre's bearing (``"bearing"``)."""

    def __init__(self, mode: str = "paper", psi_frame: str = "world"):
        super().__init__()
        if mode not in HEADS:
            raise ValueError(f"head must be one of {HEADS}, got {mode!r}")
        if psi_frame not in PSI_FRAMES:
            raise ValueError(f"psi_frame must be one of {PSI_FRAMES}, got {psi_frame!r}")
        self.mode, self.psi_frame = mode, psi_frame

    def forward(self, z, anchor=None, scale=None):
        """``anchor``: ``(rho, phi)`` of the segment frame; ``scale`` (batch, 1): the unit of the
        offsets and radii (the ``"scaled"`` frame's ``SCALED_UNIT rho``), metres when None."""
        t, psi, radii = z[..., :2], z[..., 2:3], z[..., 3:5]
        if self.mode == "log_shape":
            psi, radii = shape_to_ellipse(z[..., 2:5])
        if scale is not None:
            t = t * scale
        if anchor is not None:  # the segment frame: offsets from (rho, phi)
            rho, phi = anchor
            c, s = torch.cos(phi), torch.sin(phi)
            depth, lateral = rho + t[..., 0:1], t[..., 1:2]
            t = torch.cat([depth * c - lateral * s, depth * s + lateral * c], dim=-1)
            psi = psi + phi
        if self.psi_frame == "bearing":
            td = t.detach()
            psi = psi + bearing(td[..., 1:2], td[..., 0:1])
        if self.mode == "paper":
            radii = torch.relu(radii)
        elif self.mode == "log_radii":
            radii = torch.exp(torch.clamp(radii, max=LOG_RADIUS_MAX))
        if scale is not None:
            radii = radii * scale
        return torch.cat([t, psi, radii], dim=-1)

    def extra_repr(self):
        return f"mode={self.mode!r}, psi_frame={self.psi_frame!r}"


class EllipseNet(nn.Module):
    """Conv feature extractor -> flatten -> fully connected regressor -> radius head.

    ``forward(x, ranges)``: ``x`` the normalised scan; ``ranges`` the raw one (metres, NaN or
    <= 0 for misses), needed by the ``"segment"`` and ``"centred"`` frames for their anchor.
    """

    def __init__(
        self,
        name: str,
        features: nn.Sequential,
        regressor: nn.Sequential,
        head: RadiusHead,
        n_beams: int,
        flatten_size: int,
        frame: str = "sensor",
        angles=None,
    ):
        super().__init__()
        if frame not in FRAMES:
            raise ValueError(f"frame must be one of {FRAMES}, got {frame!r}")
        if frame != "sensor" and head.psi_frame != "world":
            raise ValueError(
                f"frame={frame!r} already measures psi from the segment's bearing: "
                "use psi_frame='world' with it"
            )
        self.name = name
        self.n_beams = n_beams
        self.flatten_size = flatten_size
        self.frame = frame
        self.features = features
        self.regressor = regressor
        self.head = head
        if frame != "sensor":
            self.register_buffer("angles", torch.as_tensor(np.asarray(angles), dtype=torch.float32).clone())
        self.macs_per_scan = count_macs(nn.Sequential(features, nn.Flatten(1), regressor), n_beams)

    def anchor(self, ranges):
        """``(rho, phi)`` ``(batch, 1)`` each: the nearest return and the mean bearing of the returns."""
        hit, rho = nearest_return(ranges.reshape(ranges.shape[0], -1))
        w = hit.to(self.angles.dtype)
        count = w.sum(-1, keepdim=True)
        rho = torch.where(count > 0, rho, torch.zeros_like(rho))
        phi = (w * self.angles).sum(-1, keepdim=True) / count.clamp(min=1.0)
        return rho.to(self.angles.dtype), phi

    def centre(self, x, phi):
        """``x`` (batch, 1, n) rolled so that the beam nearest ``phi`` is the middle one, and that
        beam's bearing (batch, 1)."""
        n = self.n_beams
        step = self.angles[1] - self.angles[0]
        k = torch.round((phi - self.angles[0]) / step).clamp(0, n - 1).to(torch.int64)
        beams = torch.remainder(torch.arange(n, device=x.device) + (k - n // 2), n)
        return torch.gather(x, -1, beams.unsqueeze(1).expand_as(x)), self.angles[0] + k.to(step.dtype) * step

    def forward(self, x, ranges=None):
        if x.dim() == 2:  # (batch, n_beams) -> (batch, 1, n_beams)
            x = x.unsqueeze(1)
        anchor = None
        if self.frame != "sensor":
            if ranges is None:
                raise ValueError(
                    f"the {self.frame} frame needs the raw ranges: run the net behind its "
                    "normaliser (with_normalizer), which passes them"
                )
            anchor = self.anchor(ranges)
            if self.frame == "centred":
                x, phi = self.centre(x, anchor[1])
                anchor = (anchor[0], phi)
        z = self.regressor(self.features(x).flatten(1))
        if anchor is None:
            return self.head(z)
        return self.head(z, anchor, SCALED_UNIT * anchor[0] if self.frame == "scaled" else None)


def _conv_stack(recipe, in_channels: int = 1, norm: str = "none") -> nn.Sequential:
    layers, c = [], in_channels
    for item in recipe:
        if item == "pool":
            layers.append(nn.MaxPool1d(2))
        else:
            out, k, stride, pad = item
            layers.append(nn.Conv1d(c, out, k, stride=stride, padding=pad))
            if norm == "batch":
                layers.append(nn.BatchNorm1d(out))
            layers.append(nn.ReLU())
            c = out
    return nn.Sequential(*layers)


def fold_batchnorm(model: nn.Module) -> nn.Module:
    """Every ``Conv1d`` followed by a ``BatchNorm1d`` becomes one ``Conv1d`` (in place; returns
    ``model``): ``w' = w g / s``, ``b' = (b - mu) g / s + beta`` with ``s = sqrt(var + eps)``, the
    normalisation in eval mode. A net built with ``norm="batch"`` is then the paper's net, layer
    for layer and parameter for parameter, and computes what it computed in eval mode."""
    for parent in [m for m in model.modules() if isinstance(m, nn.Sequential)]:
        items = list(parent)
        if not any(isinstance(m, nn.BatchNorm1d) for m in items):
            continue
        kept = []
        for m in items:
            if isinstance(m, nn.BatchNorm1d):  # _conv_stack puts one right after each conv (with a bias)
                conv = kept[-1]
                with torch.no_grad():
                    scale = m.weight / torch.sqrt(m.running_var + m.eps)
                    conv.weight.mul_(scale.reshape(-1, 1, 1))
                    conv.bias.copy_((conv.bias - m.running_mean) * scale + m.bias)
            else:
                kept.append(m)
        parent._modules.clear()
        for j, m in enumerate(kept):
            parent.add_module(str(j), m)
    return model


def _fc_stack(in_features: int, hidden, n_out: int = 5) -> nn.Sequential:
    layers, f = [], in_features
    for h in hidden:
        layers += [nn.Linear(f, h), nn.ReLU()]
        f = h
    layers.append(nn.Linear(f, n_out))
    return nn.Sequential(*layers)


def _output_length(recipe, n_beams: int) -> int:
    """Length after the conv stack (PyTorch's floor rule for conv and max pooling)."""
    length = n_beams
    for item in recipe:
        if item == "pool":
            length //= 2
        else:
            _, k, stride, pad = item
            length = (length + 2 * pad - k) // stride + 1
        if length < 1:
            raise ValueError(f"n_beams={n_beams} is too short for this network")
    return length


def init_weights(model: nn.Module, init: str = "default") -> nn.Module:
    """Re-initialise every conv and linear layer in place (see the module docstring)."""
    if init not in INITS:
        raise ValueError(f"init must be one of {INITS}, got {init!r}")
    if init == "default":
        return model
    for m in model.modules():
        if isinstance(m, (nn.Conv1d, nn.Linear)):
            if init == "kaiming":
                nn.init.kaiming_normal_(m.weight, mode="fan_in", nonlinearity="relu")
            else:
                nn.init.xavier_uniform_(m.weight)
            if m.bias is not None:
                nn.init.zeros_(m.bias)
    return model


def build_model(
    name: str,
    n_beams: int = 1081,
    head: str = "paper",
    init: str = "default",
    psi_frame: str = "world",
    frame: str = "sensor",
    angle_min_deg: float = -135.0,
    angle_increment_deg: float = 0.25,
    norm: str = "none",
) -> EllipseNet:
    """One of the paper's nets (``"alexnet"`` or ``"vgg"``) for scans of ``n_beams`` beams.

    The input must already be normalised (see :class:`Normalizer` and :func:`with_normalizer`).
    ``norm="batch"``: batch normalisation after every conv while training (a deep net without it
    learns slowly); :func:`fold_batchnorm` turns the trained net into the paper's.
    """
    if norm not in NORMS:
        raise ValueError(f"norm must be one of {NORMS}, got {norm!r}")
    if name == "alexnet":
        recipe, hidden = ALEXNET_FEATURES, ALEXNET_HIDDEN
    elif name == "vgg":
        recipe, hidden = VGG_FEATURES, VGG_HIDDEN
    else:
        raise ValueError(f"name must be one of {MODEL_NAMES}, got {name!r}")
    channels = [item[0] for item in recipe if item != "pool"][-1]
    flatten_size = channels * _output_length(recipe, n_beams)
    angles = np.radians(angle_min_deg + angle_increment_deg * np.arange(n_beams))
    net = EllipseNet(
        name,
        _conv_stack(recipe, norm=norm),
        _fc_stack(flatten_size, hidden),
        RadiusHead(head, psi_frame),
        n_beams,
        flatten_size,
        frame,
        angles,
    )
    return init_weights(net, init)


class ScanDetector(nn.Sequential):
    """``[Normalizer, EllipseNet]``: raw ranges in, ellipse out; the net also gets the raw ranges
    (the anchor of the segment frame). Same layout and state-dict keys as ``nn.Sequential``."""

    def forward(self, ranges):
        return self[1](self[0](ranges), ranges)


def with_normalizer(
    net: nn.Module, lo, hi, miss=MISS, relative: bool = False, scaled: bool = False
) -> nn.Sequential:
    """``ScanDetector(Normalizer(lo, hi, miss, relative, scaled), net)``: raw ranges (NaN for misses)
    in, ellipse out."""
    return ScanDetector(Normalizer(lo, hi, miss, relative, scaled), net)


def count_parameters(model: nn.Module) -> int:
    """Trainable parameters."""
    return sum(p.numel() for p in model.parameters() if p.requires_grad)


def count_macs(model: nn.Module, n_beams: int) -> int:
    """Multiply-accumulates of the conv and linear layers for one scan (dummy forward, batch 1)."""
    macs = []

    def hook(m, inputs, output):
        if isinstance(m, nn.Conv1d):
            k = m.kernel_size[0] * m.in_channels // m.groups
            macs.append(output.shape[-1] * m.out_channels * k)
        else:
            macs.append(m.in_features * m.out_features)

    handles = [
        m.register_forward_hook(hook) for m in model.modules() if isinstance(m, (nn.Conv1d, nn.Linear))
    ]
    modes = [(m, m.training) for m in model.modules()]
    model.eval()  # a dummy scan must not move batch norm's running statistics
    try:
        with torch.no_grad():
            p = next(model.parameters())
            model(torch.zeros(1, 1, n_beams, dtype=p.dtype, device=p.device))
    finally:
        for h in handles:
            h.remove()
        for m, training in modes:
            m.training = training
    return int(sum(macs))


def macs_per_scan(model: nn.Module) -> int:
    """The MACs per scan of a net from :func:`build_model` (also behind a :class:`Normalizer`)."""
    for m in model.modules():
        if isinstance(m, EllipseNet):
            return m.macs_per_scan
    raise TypeError("not an EllipseNet")
