"""The ArcFace ONNX backend: loading, preprocessing and errors, with tiny models built here."""

from __future__ import annotations

import hashlib

import numpy as np
import onnx
import pytest
from onnx import TensorProto, helper, numpy_helper

from igate.identity.align import MEDIAPIPE_TO_ARCFACE_112
from igate.identity.embedder import EmbedderModelError, EmbedderSpec
from igate.identity.onnx_embedder import ArcFaceOnnxEmbedder, arcface_preprocess
from igate.perception.types import FaceDetection

W = np.random.default_rng(3).normal(size=(3 * 4, 8)).astype(np.float32)


def tiny_model(path, *, side=112, batch="N", out_dim_dynamic=False):
    """x (N,3,S,S) -> mean of each channel's 4 quadrants (N,3,2,2) -> (N, 12) @ W -> (N, 8).

    AveragePool with kernel and stride S/2 gives the quadrant means: position-sensitive, so the test also catches a wrong channel order
    (BGR vs RGB) or a transposed image (HWC vs CHW).
    """
    half = side // 2
    x = helper.make_tensor_value_info("x", TensorProto.FLOAT, [batch, 3, side, side])
    y = helper.make_tensor_value_info("emb", TensorProto.FLOAT, [batch, None if out_dim_dynamic else 8])
    nodes = [
        helper.make_node("AveragePool", ["x"], ["p"], kernel_shape=[half, half], strides=[half, half]),
        helper.make_node("Flatten", ["p"], ["f"], axis=1),
        helper.make_node("MatMul", ["f", "W"], ["emb"]),
    ]
    graph = helper.make_graph(nodes, "tiny_arcface", [x], [y], initializer=[numpy_helper.from_array(W, "W")])
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 13)])
    model.ir_version = 8
    onnx.checker.check_model(model)
    onnx.save(model, str(path))
    return path


def reference_embedding(chip_rgb: np.ndarray) -> np.ndarray:
    x = (chip_rgb.astype(np.float64) - 127.5) / 127.5  # HWC RGB
    q = []
    for c in range(3):
        for r in range(2):
            for k in range(2):
                q.append(x[r * 56 : (r + 1) * 56, k * 56 : (k + 1) * 56, c].mean())
    e = np.array(q) @ W.astype(np.float64)
    return e / np.linalg.norm(e)


@pytest.fixture(scope="module")
def model_path(tmp_path_factory):
    return tiny_model(tmp_path_factory.mktemp("onnx") / "tiny.onnx")


def test_preprocess_is_rgb_chw_scaled_to_unit_range():
    chip = np.zeros((1, 112, 112, 3), np.uint8)
    chip[0, :, :, 0] = 255
    x = arcface_preprocess(chip)
    assert x.shape == (1, 3, 112, 112) and x.dtype == np.float32
    assert x[0, 0].min() == 1.0 and x[0, 1].max() == pytest.approx(-1.0) and x[0, 2].max() == pytest.approx(-1.0)


def test_embedding_matches_a_numpy_reference(model_path):
    emb = ArcFaceOnnxEmbedder(model_path)
    assert emb.dim == 8 and emb.chip_size_px == 112
    sha = hashlib.sha256(model_path.read_bytes()).hexdigest()
    assert emb.embedder_id == f"arcface_onnx:{sha[:16]}/aligned"
    rng = np.random.default_rng(0)
    chips = rng.integers(0, 256, size=(3, 112, 112, 3), dtype=np.uint8)
    out = emb.embed_chips(chips)
    assert out.shape == (3, 8) and out.dtype == np.float32
    for c, e in zip(chips, out):
        np.testing.assert_allclose(e, reference_embedding(c), atol=1e-5)
    # a fixed batch of 1 is handled by running row by row; dynamic output dims are probed
    fixed = ArcFaceOnnxEmbedder(tiny_model(model_path.parent / "b1.onnx", batch=1, out_dim_dynamic=True))
    assert fixed.dim == 8
    np.testing.assert_allclose(fixed.embed_chips(chips), out, atol=1e-6)


def test_aligned_chip_puts_mediapipe_keypoints_on_the_template(model_path):
    """A synthetic face: dots at keypoints in a 400x300 frame, rotated 20 deg and scaled;
    after alignment the dots must land on the ArcFace template points (within 1.5 px)."""
    emb = ArcFaceOnnxEmbedder(model_path)
    ang = np.deg2rad(20.0)
    R = np.array([[np.cos(ang), -np.sin(ang)], [np.sin(ang), np.cos(ang)]]) * 1.7
    src_tpl = MEDIAPIPE_TO_ARCFACE_112
    kp = (src_tpl - 56.0) @ R.T + np.array([210.0, 140.0])
    img = np.zeros((300, 400, 3), np.uint8)
    colours = [(255, 0, 0), (0, 255, 0), (0, 0, 255), (255, 255, 0)]
    for (x, y), col in zip(kp, colours):
        yy, xx = np.mgrid[0:300, 0:400]
        img[(xx - x) ** 2 + (yy - y) ** 2 <= 9] = col
    kp6 = np.vstack([kp, kp[:2] + [[-40, 0], [40, 0]]])  # ears: not used by the fit
    det = FaceDetection(
        box_norm=(0.3, 0.2, 0.4, 0.5),
        keypoints_norm=kp6 / [400, 300],
        score=0.9,
        seq=0,
        t_rx=0.0,
        image_w_px=400,
        image_h_px=300,
    )
    chip = emb.prepare(img, det)
    assert chip.shape == (112, 112, 3)
    for (tx, ty), col in zip(src_tpl, colours):
        mask = np.abs(chip.astype(int) - col).sum(axis=2) < 120  # bilinear edges blur the dots
        ys, xs = np.nonzero(mask)
        assert len(xs) > 3, col
        assert abs(xs.mean() - tx) < 1.5 and abs(ys.mean() - ty) < 1.5, (col, xs.mean(), ys.mean(), tx, ty)


def test_padded_crop_option(model_path):
    emb = ArcFaceOnnxEmbedder(model_path, crop="padded", padded_margin=0.25)
    assert emb.embedder_id.endswith("/padded0.25")
    img = np.zeros((200, 200, 3), np.uint8)
    img[50:150, 50:150] = 200
    det = FaceDetection((0.3, 0.3, 0.4, 0.4), np.full((6, 2), 0.5), 0.9, 0, 0.0, 200, 200)
    chip = emb.prepare(img, det)
    assert chip.shape == (112, 112, 3)
    # box 60..140 px grown by 20 px each side = 40..160: the bright square spans 50..150 of it
    assert chip[56, 56, 0] == 200 and chip[2, 2, 0] == 0


def test_missing_corrupt_pinned_and_wrong_shape_models_raise_typed_errors(tmp_path, model_path):
    with pytest.raises(EmbedderModelError, match="does not exist"):
        ArcFaceOnnxEmbedder(tmp_path / "nope.onnx")
    bad = tmp_path / "corrupt.onnx"
    bad.write_bytes(b"this is not a protobuf" * 100)
    with pytest.raises(EmbedderModelError, match="not a loadable ONNX model"):
        ArcFaceOnnxEmbedder(bad)
    truncated = tmp_path / "trunc.onnx"
    truncated.write_bytes(model_path.read_bytes()[:200])
    with pytest.raises(EmbedderModelError):
        ArcFaceOnnxEmbedder(truncated)
    with pytest.raises(EmbedderModelError, match="SHA-256"):
        ArcFaceOnnxEmbedder(model_path, model_sha256="0" * 64)
    ok = ArcFaceOnnxEmbedder(model_path, model_sha256=hashlib.sha256(model_path.read_bytes()).hexdigest().upper())
    assert ok.dim == 8
    with pytest.raises(EmbedderModelError, match=r"expected \(N, 3, 112, 112\)"):
        ArcFaceOnnxEmbedder(tiny_model(tmp_path / "64.onnx", side=64))
    with pytest.raises(EmbedderModelError, match="no model file"):
        EmbedderSpec(kind="arcface_onnx")


def test_spec_builds_the_onnx_backend(model_path):
    emb = EmbedderSpec(kind="arcface_onnx", model_path=str(model_path)).build()
    assert isinstance(emb, ArcFaceOnnxEmbedder) and emb.dim == 8


def test_wrong_chip_batches_raise(model_path):
    from igate.identity.embedder import CropError

    emb = ArcFaceOnnxEmbedder(model_path)
    with pytest.raises(CropError, match=r"\(n, 112, 112, 3\)"):
        emb.embed_chips(np.zeros((1, 150, 150, 3), np.uint8))
    assert emb.embed_chips(np.zeros((0, 112, 112, 3), np.uint8)).shape == (0, 8)
