"""ONNX export (normalisation inside the graph) and the torch-free runtime detector."""

import json
import subprocess
import sys
import textwrap

import numpy as np
import pytest
import torch

from ellipsemap.learn.export import export_onnx, parity
from ellipsemap.learn.models import build_model
from ellipsemap.runtime import Detector, GeometryMismatch
from ellipsemap.sensor import LidarGeometry

G = LidarGeometry()


@pytest.fixture(scope="module", params=["vgg", "alexnet"])
def exported(request, tmp_path_factory):
    torch.manual_seed(0)
    net = build_model(request.param, head="log_radii", init="kaiming")
    path = tmp_path_factory.mktemp("exports") / f"{request.param}.onnx"
    lo, hi = 0.0, 10.0
    card = export_onnx(net, lo, hi, path, G, name=request.param, extra={"dataset_checksum": "abc"})
    return net, lo, hi, path, card


def scans(n=16, seed=0):
    rng = np.random.default_rng(seed)
    d = rng.uniform(1, 8, n)
    b = rng.uniform(-2, 2, n)
    e = np.stack(
        [
            d * np.cos(b),
            d * np.sin(b),
            rng.uniform(-1.5, 1.5, n),
            rng.uniform(0.2, 0.5, n),
            rng.uniform(0.05, 0.2, n),
        ],
        1,
    )
    return G.cast_each(e) + rng.normal(0, 0.01, (n, G.n_beams))


def test_onnx_matches_a_float64_torch_run(exported):
    net, lo, hi, path, _ = exported
    assert parity(net, lo, hi, path, scans()) <= 1e-5


def test_card_describes_the_model(exported):
    net, _, _, path, card = exported
    on_disk = json.loads(path.with_suffix(".json").read_text())
    assert on_disk == card
    assert card["sensor"] == G.as_dict() and card["opset"] >= 17
    assert card["architecture"]["params"] == sum(p.numel() for p in net.parameters())
    assert len(card["sha256"]) == 64 and card["dataset_checksum"] == "abc"


def test_detector_outputs_canonical_ellipses_for_any_batch(exported):
    path = exported[3]
    det = Detector.from_onnx(path, threads=1)
    for n in (1, 10, 33):
        out = det.detect(scans(n))
        assert out.shape == (n, 5)
        assert (out[:, 3] >= out[:, 4]).all() and (out[:, 4] > 0).all()
        assert ((out[:, 2] >= -np.pi / 2) & (out[:, 2] < np.pi / 2)).all()
    assert det.detect(np.zeros((0, G.n_beams))).shape == (0, 5)


def test_detector_names_both_geometries_on_a_mismatch(exported):
    det = Detector.from_onnx(exported[3])
    with pytest.raises(GeometryMismatch, match=r"\(N, 1081\)"):
        det.detect(np.zeros((2, 768)))
    other = LidarGeometry(angle_min=-2.35, angle_increment=0.00613, n_beams=768, range_max=11.0)
    with pytest.raises(GeometryMismatch, match="768 beams.*1081 beams"):
        det.check_geometry(other)


def test_a_model_that_does_not_match_its_card_is_refused(exported, tmp_path):
    path = exported[3]
    card = json.loads(path.with_suffix(".json").read_text())
    card["sha256"] = "0" * 64
    with pytest.raises(ValueError, match="does not match the sha256"):
        Detector.from_onnx(path, card=card)


def test_runtime_detector_runs_where_torch_cannot_be_imported(exported):
    path = exported[3]
    code = textwrap.dedent(f"""
        import sys
        class NoTorch:
            def find_spec(self, name, path=None, target=None):
                if name.split('.')[0] in ('torch', 'lightning', 'hydra'):
                    raise ImportError('torch is not installed on the drone')
        sys.meta_path.insert(0, NoTorch())
        import numpy as np
        from ellipsemap.runtime import Detector
        det = Detector.from_onnx({str(path)!r})
        out = det.detect(np.full((3, 1081), 2.0))
        assert out.shape == (3, 5)
        assert not any(m.split('.')[0] in ('torch', 'lightning') for m in sys.modules)
        print('ok')
    """)
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert proc.returncode == 0 and "ok" in proc.stdout, proc.stderr


def test_a_large_batch_is_split_and_gives_the_same_answer(exported):
    det = Detector.from_onnx(exported[3], max_batch=7)
    x = scans(20)
    whole = Detector.from_onnx(exported[3]).detect(x)
    assert np.allclose(det.detect(x), whole, atol=1e-5)


def test_miss_far_and_bearing_frame_export_with_parity(tmp_path):
    """The input variant (misses as far) and the head variant (psi relative to the bearing) run in
    ONNX Runtime as in float64 torch, and the bearing head adds exactly atan2(ty, tx) to psi."""
    torch.manual_seed(1)
    net = build_model("vgg", head="log_radii", init="kaiming", psi_frame="bearing")
    card = export_onnx(net, 0.1, 10.0, tmp_path / "v.onnx", G, name="vgg", miss=10.0)
    assert card["normalization"]["miss"] == 10.0 and card["architecture"]["psi_frame"] == "bearing"
    x = scans()
    assert parity(net, 0.1, 10.0, tmp_path / "v.onnx", x, miss=10.0) <= 1e-5
    world = build_model("vgg", head="log_radii", init="kaiming", psi_frame="world")
    world.load_state_dict(net.state_dict())
    from ellipsemap.learn.models import with_normalizer

    with torch.no_grad():
        a = with_normalizer(net, 0.1, 10.0, 10.0).double()(torch.as_tensor(x))
        b = with_normalizer(world, 0.1, 10.0, 10.0).double()(torch.as_tensor(x))
    np.testing.assert_allclose((a - b)[:, 2].numpy(), torch.atan2(b[:, 1], b[:, 0]).numpy(), atol=1e-9)
    np.testing.assert_allclose(a[:, [0, 1, 3, 4]].numpy(), b[:, [0, 1, 3, 4]].numpy(), atol=1e-12)


def test_runtime_takes_the_detection_noise_from_the_card(exported, tmp_path):
    from ellipsemap.mapping import MappingConfig
    from ellipsemap.runtime import SituationAwareness

    _, _, _, path, card = exported
    sigma = [0.05, 0.06, 0.4, 0.03, 0.025]
    for f in (path, path.with_suffix(".json")):
        (tmp_path / f.name).write_bytes(f.read_bytes())
    table = {
        "range": [2.0, 6.0],
        "sigma": [[0.02, 0.004, 0.4, 0.04, 0.02], [0.03, 0.008, 0.2, 0.03, 0.02]],
        "n": [100, 100],
    }
    (tmp_path / path.with_suffix(".json").name).write_text(
        json.dumps({**card, "detection_sigma": sigma, "detection_sigma_polar": table})
    )
    model = tmp_path / path.name
    cfg = SituationAwareness.from_model(model).map_config
    assert cfg.detection_sigma == tuple(sigma) and cfg.detection_frame == "sensor"
    polar = SituationAwareness.from_model(model, noise="card_polar").map_config
    assert polar.detection_frame == "polar" and polar.detection_sigma_range == (2.0, 6.0)
    assert polar.detection_sigma == tuple(tuple(row) for row in table["sigma"])
    default = MappingConfig().detection_sigma
    assert SituationAwareness.from_model(model, noise="mapping").map_config.detection_sigma == default
    assert SituationAwareness.from_model(path).map_config.detection_sigma == default  # a card without it
    with pytest.raises(ValueError, match="detector.noise"):
        SituationAwareness.from_model(model, noise="guess")


def test_segment_frame_is_an_offset_from_the_nearest_return_and_mean_bearing(tmp_path):
    """frame=segment: the same parameters; the outputs are the sensor-frame ones moved to the
    anchor (nearest return rho, mean bearing phi of the returns), and ONNX agrees with float64."""
    from ellipsemap.learn.models import with_normalizer

    torch.manual_seed(2)
    seg = build_model("vgg", head="log_radii", init="kaiming", frame="segment")
    plain = build_model("vgg", head="log_radii", init="kaiming")
    assert sum(p.numel() for p in seg.parameters()) == sum(p.numel() for p in plain.parameters()) == 1846505
    plain.load_state_dict({k: v for k, v in seg.state_dict().items() if k != "angles"})
    x = scans()
    x[:, :40] = 0.0  # a miss given as 0 is a miss too
    with torch.no_grad():
        z = with_normalizer(plain, 0.0, 10.0).double()(torch.as_tensor(x))
        out = with_normalizer(seg, 0.0, 10.0).double()(torch.as_tensor(x))
    hit = np.isfinite(x) & (x > 0)
    rho = np.where(hit, x, np.inf).min(1)
    phi = np.array([G.angles[h].mean() for h in hit])
    u = np.stack([np.cos(phi), np.sin(phi)], 1)
    n = np.stack([-np.sin(phi), np.cos(phi)], 1)
    centre = (rho + z[:, 0].numpy())[:, None] * u + z[:, 1].numpy()[:, None] * n
    np.testing.assert_allclose(out[:, :2].numpy(), centre, atol=1e-5)  # float32 beam angles
    np.testing.assert_allclose(out[:, 2].numpy(), z[:, 2].numpy() + phi, atol=1e-6)
    np.testing.assert_allclose(out[:, 3:].numpy(), z[:, 3:].numpy(), atol=1e-12)
    export_onnx(seg, 0.0, 10.0, tmp_path / "s.onnx", G, name="vgg")
    assert parity(seg, 0.0, 10.0, tmp_path / "s.onnx", x) <= 1e-5
    with pytest.raises(ValueError, match="raw ranges"):
        seg(torch.zeros(2, G.n_beams))
    with pytest.raises(ValueError, match="psi_frame"):
        build_model("vgg", frame="segment", psi_frame="bearing")


def test_relative_input_is_the_depth_behind_the_nearest_return(tmp_path):
    """normalization=relative: a return at depth d behind the scan's nearest one is (d + offset) / span,
    a miss (NaN or 0) is 0, whatever the range of the object; ONNX agrees with float64 torch."""
    from ellipsemap.learn.models import Normalizer

    x = scans()
    x[:, :40] = 0.0
    norm = Normalizer(-0.1, 0.9, relative=True)
    out = norm(torch.as_tensor(x)).numpy()
    hit = np.isfinite(x) & (x > 0)
    rho = np.where(hit, x, np.inf).min(1, keepdims=True)
    np.testing.assert_allclose(out[hit], ((x - rho + 0.1) / 1.0)[hit], atol=1e-6)
    assert np.all(out[~hit] == 0.0)
    moved = np.where(hit, x + 2.0, x)  # the same returns 2 m farther: the same input
    np.testing.assert_allclose(norm(torch.as_tensor(moved)).numpy(), out, atol=1e-5)
    torch.manual_seed(3)
    net = build_model("vgg", head="log_radii", init="kaiming", frame="segment")
    card = export_onnx(net, -0.1, 0.9, tmp_path / "r.onnx", G, name="vgg", relative=True)
    assert card["normalization"]["relative"] is True
    assert parity(net, -0.1, 0.9, tmp_path / "r.onnx", x, relative=True) <= 1e-5


def test_centred_frame_turns_with_the_scan_and_exports(tmp_path):
    """frame=centred: the segment rolled to the middle beam. The same returns turned by k beams give
    the same ellipse turned by k beam increments (exactly, whatever the net's weights: the net sees
    the same input), where a plain segment-frame net gives another shape; ONNX agrees with float64."""
    from ellipsemap.learn.models import with_normalizer

    torch.manual_seed(4)
    net = build_model("vgg", head="log_radii", init="kaiming", frame="centred")
    assert sum(p.numel() for p in net.parameters()) == 1846505
    r = np.full((3, G.n_beams), np.nan)
    arc = 4.0 + 0.3 * (1 - np.sqrt(1 - np.linspace(-0.9, 0.9, 41) ** 2))
    r[0, 200:241], r[1, 600:641], r[2, 1030:1071] = arc, arc, arc
    with torch.no_grad():
        out = with_normalizer(net, -0.1, 0.9, relative=True).double()(torch.as_tensor(r)).numpy()
        seg = build_model("vgg", head="log_radii", init="kaiming", frame="segment")
        seg.load_state_dict(net.state_dict())
        plain = with_normalizer(seg, -0.1, 0.9, relative=True).double()(torch.as_tensor(r)).numpy()
    for i, k in ((1, 400), (2, 830)):
        turn = k * G.angle_increment
        c, s = np.cos(turn), np.sin(turn)
        np.testing.assert_allclose(
            out[i, :2], [c * out[0, 0] - s * out[0, 1], s * out[0, 0] + c * out[0, 1]], atol=1e-4
        )
        np.testing.assert_allclose(out[i, 2], out[0, 2] + turn, atol=1e-4)
        np.testing.assert_allclose(out[i, 3:], out[0, 3:], atol=1e-9)
    assert np.abs(plain[1, 3:] - plain[0, 3:]).max() > 1e-3  # not so without centring
    export_onnx(net, -0.1, 0.9, tmp_path / "c.onnx", G, name="vgg", relative=True)
    assert parity(net, -0.1, 0.9, tmp_path / "c.onnx", np.concatenate([r, scans()]), relative=True) <= 1e-5


@pytest.mark.parametrize("head", ["log_radii", "log_shape"])
def test_scaled_frame_is_scale_equivariant_and_exports(tmp_path, head):
    """frame=scaled: the same outline k times larger and k times farther (every range times k) is the
    same input, so the ellipse comes out k times larger and farther with the same psi, exactly,
    whatever the weights; not so in the segment frame; the input is (d / (0.1 rho) + offset) / span;
    ONNX agrees with float64."""
    from ellipsemap.learn.models import Normalizer, with_normalizer

    torch.manual_seed(5)
    net = build_model("vgg", head=head, init="kaiming", frame="scaled")
    assert sum(p.numel() for p in net.parameters()) == 1846505
    r = np.full((1, G.n_beams), np.nan)
    r[0, 500:541] = 4.0 + 0.3 * (1 - np.sqrt(1 - np.linspace(-0.9, 0.9, 41) ** 2))
    x = Normalizer(-0.1, 0.9, relative=True, scaled=True)(torch.as_tensor(r)).numpy()
    np.testing.assert_allclose(x[0, 500:541], (r[0, 500:541] - 4.0) / 0.4 + 0.1, atol=1e-6)
    assert np.all(x[0, :500] == 0.0)
    far = np.concatenate([r, 2.5 * r])
    with torch.no_grad():
        out = (
            with_normalizer(net, -0.1, 0.9, relative=True, scaled=True).double()(torch.as_tensor(far)).numpy()
        )
        seg = build_model("vgg", head=head, init="kaiming", frame="segment")
        seg.load_state_dict(net.state_dict())
        plain = with_normalizer(seg, -0.1, 0.9, relative=True).double()(torch.as_tensor(far)).numpy()
    np.testing.assert_allclose(out[1, [0, 1, 3, 4]], 2.5 * out[0, [0, 1, 3, 4]], rtol=1e-9)
    np.testing.assert_allclose(out[1, 2], out[0, 2], atol=1e-9)
    assert np.abs(plain[1, 3:] - 2.5 * plain[0, 3:]).max() > 1e-3  # the segment frame is not
    card = export_onnx(net, -0.1, 0.9, tmp_path / "s.onnx", G, name="vgg", relative=True, scaled=True)
    assert card["normalization"]["scaled"] is True and card["architecture"]["frame"] == "scaled"
    assert (
        parity(
            net, -0.1, 0.9, tmp_path / "s.onnx", np.concatenate([far, scans()]), relative=True, scaled=True
        )
        <= 1e-5
    )


def test_quantisation_aware_fine_tuning_exports_an_integer_graph(tmp_path):
    """learn/qat.py: the conv stack behind the first conv and the regressor get fake quantisation
    (11 fused conv + ReLU, 3 linear), a few steps of fine-tuning lower the loss, and the QDQ export
    is that model: run in float by ONNX Runtime it equals the fake-quantised torch net; with ORT's
    optimisations every conv but the float first one runs on the integer kernels (QLinearConv)."""
    import onnx
    import onnxruntime as ort
    import torch.ao.quantization as tq

    from ellipsemap.learn import qat
    from ellipsemap.learn.loss import characteristic_points_loss_symmetric
    from ellipsemap.learn.models import with_normalizer

    torch.manual_seed(5)
    det = with_normalizer(
        build_model("vgg", head="log_radii", init="kaiming", frame="segment"), -0.1, 0.9, relative=True
    )
    x = scans(64, seed=1)
    y = np.column_stack([np.full(64, 4.0), np.zeros(64), np.zeros(64), np.full(64, 0.3), np.full(64, 0.2)])

    class Split:  # what finetune draws batches from
        def __len__(self):
            return len(x)

        def gather(self, idx, fill=np.nan):
            return x[idx], y[idx]

    qat.prepare(det)
    assert sum(isinstance(m, tq.FakeQuantize) for m in det.modules()) >= 12
    with torch.no_grad():
        before = float(
            characteristic_points_loss_symmetric(
                det(torch.as_tensor(x, dtype=torch.float32)), torch.as_tensor(y, dtype=torch.float32)
            )
        )
    run = qat.finetune(
        det,
        Split(),
        characteristic_points_loss_symmetric,
        steps=12,
        lr=1e-3,
        batch_size=32,
        calibration_batches=2,
    )
    with torch.no_grad():
        ref = det(torch.as_tensor(x, dtype=torch.float32)).numpy()
    after = float(
        characteristic_points_loss_symmetric(torch.as_tensor(ref), torch.as_tensor(y, dtype=torch.float32))
    )
    assert run["steps"] == 12 and after < before
    weights = qat._weight_quantisers(det)  # after the fine-tune: int8's clamp back
    assert len(weights) == 14 and all(
        (w.activation_post_process.quant_min, w.activation_post_process.quant_max) == (-128, 127)
        for w in weights
    )
    top = [
        float((mod.weight / w.scale.reshape(-1, *[1] * (mod.weight.dim() - 1))).abs().max())
        for mod in det.modules()
        if (w := getattr(mod, "weight_fake_quant", None)) is not None
    ]
    assert len(top) == 14 and max(top) <= 63.5 + 1e-3 and min(top) > 40.0  # 7 bits used, never clamped
    qat.export_qdq(det, tmp_path / "q.onnx", G.n_beams)
    ops = [n.op_type for n in onnx.load(str(tmp_path / "q.onnx")).graph.node]
    assert ops.count("Conv") == 12 and ops.count("QuantizeLinear") >= 12
    assert len(onnx.load(str(tmp_path / "q.onnx")).graph.value_info) == 0  # no exporter shapes to warn about
    plain = ort.SessionOptions()
    plain.graph_optimization_level = ort.GraphOptimizationLevel.ORT_DISABLE_ALL
    got = ort.InferenceSession(str(tmp_path / "q.onnx"), plain, providers=["CPUExecutionProvider"]).run(
        None, {"ranges": x.astype(np.float32)}
    )[0]
    diff = np.abs(got - ref)  # float rounding can flip a value across a
    assert np.median(diff) < 1e-5 and diff.max() < 0.05  # quantisation step: rare, one step's size
    opt = ort.SessionOptions()
    opt.optimized_model_filepath = str(tmp_path / "q.opt.onnx")
    ort.InferenceSession(str(tmp_path / "q.onnx"), opt, providers=["CPUExecutionProvider"])
    fused = [n.op_type for n in onnx.load(str(tmp_path / "q.opt.onnx")).graph.node]
    assert fused.count("Conv") == 1 and fused.count("QLinearConv") + fused.count("ConvInteger") >= 11


def _fixed_label_split(seed):
    """64 scans, every label one ellipse 4 m ahead, and a split class that draws from them."""
    x = scans(64, seed=seed)
    y = np.column_stack([np.full(64, 4.0), np.zeros(64), np.zeros(64), np.full(64, 0.3), np.full(64, 0.2)])

    class Split:
        def __len__(self):
            return len(x)

        def gather(self, idx, fill=np.nan):
            return x[idx], y[idx]

    return x, y, Split


def test_qat_ends_at_its_best_validation_state_when_the_fine_tune_drifts_off():
    """learn/qat.finetune with validation scans: scored against the calibrated net's own answers
    (validation loss 0 before the first step), a fine-tune on other labels only drifts away, and it
    ends at that first state; scored against the training labels, it ends at a later step, below
    where it began."""
    import copy

    from ellipsemap.learn import qat
    from ellipsemap.learn.loss import characteristic_points_loss_symmetric as loss_fn
    from ellipsemap.learn.models import with_normalizer

    x, y, Split = _fixed_label_split(seed=1)

    torch.manual_seed(5)
    det = with_normalizer(
        build_model("vgg", head="log_radii", init="kaiming", frame="segment"), -0.1, 0.9, relative=True
    )
    qat.prepare(det)
    twin = copy.deepcopy(det)
    qat.calibrate(twin, Split(), 2, 32, np.random.default_rng(0))  # finetune's calibration, seed 0
    with torch.no_grad():
        own = twin.eval()(torch.as_tensor(x, dtype=torch.float32)).numpy()

    def run(det, val):
        out = qat.finetune(
            det, Split(), loss_fn, steps=12, lr=1e-3, batch_size=32, calibration_batches=2,
            val=val, eval_every=4,
        )  # fmt: skip
        with torch.no_grad():
            return out, float(loss_fn(det(torch.as_tensor(x, dtype=torch.float32)), torch.as_tensor(val[1])))

    drifted, final = run(copy.deepcopy(det), (x, own))
    assert sorted(drifted["val_loss"]) == [0, 4, 8, 12] and drifted["val_loss"][0] < 1e-6
    assert drifted["best_step"] == 0
    drift = min(drifted["val_loss"][k] for k in (4, 8, 12))
    assert final < 0.5 * drift, (final, drifted)  # the first state again, up to freeze's one weight step
    helped, final = run(det, (x, y))
    assert helped["best_step"] > 0 and final < helped["val_loss"][0]
    with pytest.raises(ValueError, match="eval_every"):
        qat.finetune(None, Split(), loss_fn, 1, 1e-3, 32, 1, val=(x, y), eval_every=0)


def test_qat_calibration_fixes_the_median_of_the_batch_ranges():
    """learn/qat.calibrate: each activation range is the median of its per-batch minima and maxima,
    so one batch with a far return (depths many times the others') does not stretch it, and it stays
    put when the net then runs such scans; float_first_conv=False quantises the first conv too."""
    import torch.ao.quantization as tq

    from ellipsemap.learn import qat
    from ellipsemap.learn.models import with_normalizer

    torch.manual_seed(2)

    def detector(float_first):
        return qat.prepare(
            with_normalizer(
                build_model("vgg", head="log_shape", init="kaiming", frame="scaled"),
                -0.1,
                0.9,
                relative=True,
                scaled=True,
            ),
            float_first_conv=float_first,
        )

    det = detector(True)
    assert isinstance(det[1].features[0], torch.nn.Conv1d) and not hasattr(
        det[1].features[0], "weight_fake_quant"
    )
    assert len(qat._weight_quantisers(detector(False))) == len(qat._weight_quantisers(det)) + 1
    wild = scans(16, seed=9)
    wild[:, 0] = 9.5  # a far return in every scan
    batches = [scans(16, seed=s) for s in range(4)] + [wild]

    class Split:
        k = -1

        def __len__(self):
            return 16

        def gather(self, idx, fill=np.nan):
            self.k += 1
            return batches[self.k], None

    def calibrated(net, range_quantile=0.5):
        seen = []
        hook = (
            net[1]
            .features[-1]
            .register_forward_pre_hook(lambda m, i: seen.append((float(i[0].min()), float(i[0].max()))))
        )
        qat.calibrate(net, Split(), 5, 16, np.random.default_rng(0), range_quantile)
        hook.remove()
        return seen, net[1].features[-1].quant.activation_post_process

    # the highest quantile keeps the far returns' batch: the range is every batch's
    whole, tail = calibrated(detector(True), range_quantile=1.0)
    assert float(tail.activation_post_process.max_val) == pytest.approx(max(h for _, h in whole), rel=1e-5)
    assert float(tail.activation_post_process.min_val) == pytest.approx(min(lo for lo, _ in whole), abs=1e-6)
    with pytest.raises(ValueError, match="range_quantile"):
        qat.calibrate(detector(True), Split(), 5, 16, np.random.default_rng(0), 1.5)

    # several quantiles: the one with the lowest fake-quantised validation loss, its ranges as if
    # it had been the only one asked
    import copy

    from ellipsemap.learn import loss as losses

    val = (wild[:8], np.tile([[2.0, 0.5, 0.3, 0.4, 0.2]], (8, 1)))
    loss_fn = losses.characteristic_points_loss_symmetric
    template, alone = detector(True), {}
    for q in (0.0, 0.5, 1.0):
        _, fq = calibrated(single := copy.deepcopy(template), range_quantile=q)
        alone[q] = (qat._loss_on(single, val, loss_fn), float(fq.activation_post_process.max_val))
    assert len({loss for loss, _ in alone.values()}) == 3  # the quantiles differ: the choice means something
    chooser = copy.deepcopy(template)
    picked = qat.calibrate(chooser, Split(), 5, 16, np.random.default_rng(0), [0.0, 0.5, 1.0], val, loss_fn)
    assert picked == min(alone, key=lambda q: alone[q][0])
    chosen = chooser[1].features[-1].quant.activation_post_process.activation_post_process
    assert float(chosen.max_val) == pytest.approx(alone[picked][1], rel=1e-6)
    assert qat._loss_on(chooser, val, loss_fn) == pytest.approx(alone[picked][0], rel=1e-6)
    with pytest.raises(ValueError, match="validation scans"):
        qat.calibrate(detector(True), Split(), 5, 16, np.random.default_rng(0), [0.5, 1.0])

    seen, inputs = calibrated(det)
    lo, hi = np.median(seen, axis=0)
    assert seen[-1][1] > 2 * hi  # the far returns' batch, left out by the median
    got = inputs.activation_post_process
    assert float(got.min_val) == pytest.approx(lo, abs=1e-6) and float(got.max_val) == pytest.approx(
        hi, rel=1e-5
    )
    scale, _ = inputs.calculate_qparams()
    assert float(inputs.scale) == pytest.approx(float(scale)) and float(inputs.scale) * 255 <= 1.01 * (
        hi - min(lo, 0)
    )
    with torch.no_grad():
        det(torch.as_tensor(wild, dtype=torch.float32))
    assert float(got.max_val) == pytest.approx(hi, rel=1e-5)
    assert all(
        not m.observer_enabled[0]
        for m in det.modules()
        if isinstance(m, tq.FakeQuantize) and m.dtype != torch.qint8
    )


def test_the_calibration_quantile_is_one_value_or_one_per_net():
    from omegaconf import OmegaConf

    from ellipsemap.compose import ConfigError
    from ellipsemap.learn.int8 import _quantile

    per_net = OmegaConf.create({"alexnet": [0.25, 0.5], "vgg": 0.5})
    assert _quantile(per_net.alexnet, "vgg", "k") == [0.25, 0.5]
    assert _quantile(per_net, "alexnet", "k") == [0.25, 0.5] and _quantile(per_net, "vgg", "k") == [0.5]
    assert _quantile(0.75, "vgg", "k") == [0.75]
    with pytest.raises(ConfigError, match="no entry for net 'scan'"):
        _quantile(per_net, "scan", "export.qat.range_quantile")
    for bad in (2, [0.5, -0.1], []):
        with pytest.raises(ConfigError, match=r"export.qat.range_quantile=.* must be a number in \[0, 1\]"):
            _quantile(bad, "vgg", "export.qat.range_quantile")


def test_the_fine_tune_steps_are_one_count_or_one_per_net_and_zero_keeps_the_calibrated_weights():
    """export.qat.steps per net (int8.finetune_as_configured): 0 steps ends at the calibrated net
    with its weights untouched, a count steps it; a net without an entry, or a negative count, is a
    config error naming the key."""
    import copy

    from omegaconf import OmegaConf

    from ellipsemap.compose import ConfigError
    from ellipsemap.learn import qat
    from ellipsemap.learn.int8 import finetune_as_configured
    from ellipsemap.learn.loss import characteristic_points_loss_symmetric as loss_fn
    from ellipsemap.learn.models import with_normalizer

    x, y, Split = _fixed_label_split(seed=2)

    q = OmegaConf.create(
        {"steps": {"alexnet": 0, "vgg": 3}, "lr": 1e-3, "batch_size": 16, "calibration_batches": 2,
         "seed": 0, "threads": None, "eval_every": 1}
    )  # fmt: skip
    torch.manual_seed(3)
    det = with_normalizer(
        build_model("vgg", head="log_radii", init="kaiming", frame="segment"), -0.1, 0.9, relative=True
    )
    qat.prepare(det)
    weights = {k: v.clone() for k, v in det.state_dict().items() if k.endswith("weight")}

    def moved(d):
        return max(float((d.state_dict()[k] - w).abs().max()) for k, w in weights.items())

    kept = copy.deepcopy(det)
    run = finetune_as_configured(kept, Split(), loss_fn, q, (x, y), 0.5, "alexnet")
    assert run["steps"] == 0 and run["best_step"] == 0 and sorted(run["val_loss"]) == [0]
    assert run["loss_last"] is None
    stepped = copy.deepcopy(det)
    run = finetune_as_configured(stepped, Split(), loss_fn, q, (x, y), 0.5, "vgg")
    assert run["steps"] == 3 and sorted(run["val_loss"]) == [0, 1, 2, 3]
    assert moved(kept) == 0.0  # no step taken: the float weights are the trained ones
    with pytest.raises(ConfigError, match="export.qat.steps has no entry for net 'scan'"):
        finetune_as_configured(copy.deepcopy(det), Split(), loss_fn, q, (x, y), 0.5, "scan")
    q.steps = -1
    with pytest.raises(ConfigError, match=r"export.qat.steps=-1 must be a whole number"):
        finetune_as_configured(copy.deepcopy(det), Split(), loss_fn, q, (x, y), 0.5, "vgg")


def test_int8_mode_reads_the_names_and_the_earlier_booleans():
    from ellipsemap.compose import ConfigError
    from ellipsemap.learn.int8 import int8_mode

    assert [int8_mode(v) for v in (True, False, "QAT", "static", "none")] == [
        "static",
        "none",
        "qat",
        "static",
        "none",
    ]
    with pytest.raises(ConfigError, match="export.int8"):
        int8_mode("dynamic")


def test_quantisation_aware_settings_come_from_the_yaml(tmp_path):
    """Every export.qat key is read as conf/export/default.yaml has it: a missing one is named, with
    its file, before any work."""
    from hydra import compose, initialize_config_dir
    from omegaconf import open_dict

    from ellipsemap.compose import ConfigError, conf_dir
    from ellipsemap.learn.int8 import QAT_KEYS, quantize_aware

    with initialize_config_dir(str(conf_dir()), version_base=None):
        cfg = compose("config", overrides=["profile=smoke"])
    assert set(cfg.export.qat) == set(QAT_KEYS)
    with open_dict(cfg):
        del cfg.export.qat.weight_bits
    with pytest.raises(ConfigError, match=r"export\.qat\.weight_bits missing: .*conf/export/default\.yaml"):
        quantize_aware(tmp_path / "none.ckpt", tmp_path / "q.onnx", cfg, 1081, np.zeros((1, 1081)))


def test_ellipse_difference_is_modulo_pi_in_psi():
    """Parity compares ellipses: psi just under +90 deg and just over -90 deg are 2e-6 rad apart,
    which turns an rx - ry = 0.2 m shape by 4e-7 m; a circle's psi counts for nothing."""
    from ellipsemap.learn.export import ellipse_difference

    a = np.array([[1.0, 2.0, np.pi / 2 - 1e-6, 0.3, 0.1]])
    b = np.array([[1.0, 2.0, -np.pi / 2 + 1e-6, 0.3, 0.1]])
    assert ellipse_difference(a, b).max() == pytest.approx(4e-7, rel=1e-6)
    b[0, 3] = 0.2
    assert ellipse_difference(a, b)[0].tolist() == pytest.approx([0, 0, 2e-7, 0.1, 0], abs=1e-12)
    turned = np.array([[1.0, 2.0, 0.3, 0.2, 0.2]])
    assert ellipse_difference(turned, np.array([[1.0, 2.0, 1.2, 0.2, 0.2]])).max() == 0.0


def test_static_int8_weights_keep_to_the_bits_asked(tmp_path):
    """learn/int8.quantize_int8: weight_bits=7 scales every quantised weight into [-64, 64] (clear
    of the int16 saturation of ONNX Runtime's AVX2 u8s8 kernels), 8 uses int8's whole range; the
    7-bit graph still runs what the float one does, to a few steps; other widths are refused."""
    import onnx
    import onnxruntime as ort
    from onnx import numpy_helper

    from ellipsemap.compose import ConfigError
    from ellipsemap.learn.int8 import quantize_int8

    torch.manual_seed(3)
    net = build_model("vgg", head="log_radii", init="kaiming")
    export_onnx(net, 0.0, 10.0, tmp_path / "f.onnx", G, name="vgg")
    x = scans(32, seed=4).astype(np.float32)
    widest = {}
    for bits in (7, 8):
        quantize_int8(tmp_path / "f.onnx", tmp_path / f"q{bits}.onnx", x, bits)
        g = onnx.load(str(tmp_path / f"q{bits}.onnx")).graph
        weights = [numpy_helper.to_array(t) for t in g.initializer if t.data_type == onnx.TensorProto.INT8]
        assert len(weights) >= 12
        widest[bits] = max(int(np.abs(w.astype(np.int32)).max()) for w in weights)
    assert widest[7] <= 64 < widest[8]

    def run(path):
        return ort.InferenceSession(str(path), providers=["CPUExecutionProvider"]).run(None, {"ranges": x})[0]

    ref, got = run(tmp_path / "f.onnx"), run(tmp_path / "q7.onnx")
    assert np.median(np.abs(got[:, :2] - ref[:, :2])) < 0.02  # m: the centre of an untrained net
    with pytest.raises(ConfigError, match="static_weight_bits"):
        quantize_int8(tmp_path / "f.onnx", tmp_path / "q6.onnx", x, 6)


def test_an_int8_model_that_loses_too_much_is_named_with_the_fix():
    from ellipsemap.compose import ConfigError
    from ellipsemap.learn.int8 import int8_warning

    assert int8_warning("vgg", 0.0688, 0.0969, 1.5) is None  # 1.4x: the shipped int8 VGG's cost
    said = int8_warning("alexnet", 0.0695, 0.2146, 1.5)
    assert said and "alexnet.int8" in said and "3.1x" in said and "export.qat.steps" in said
    with pytest.raises(ConfigError, match="int8_max_ratio"):
        int8_warning("vgg", 0.07, 0.07, 0.5)


def test_the_int8_card_says_what_the_quantisation_aware_run_did():
    from ellipsemap.stages.export import qat_precision

    base = {"range_quantile": 0.75, "steps": 0, "best_step": 0}
    calibrated = qat_precision(base)
    assert "no fine-tuning" in calibrated and "0.75" in calibrated
    kept = qat_precision({**base, "steps": 60})
    assert "60 fine-tuning steps did not beat the calibrated net" in kept
    tuned = qat_precision({**base, "steps": 60, "best_step": 40})
    assert "step 40 of 60" in tuned and "did not beat" not in tuned
