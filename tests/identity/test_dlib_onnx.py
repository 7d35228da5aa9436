"""dlib's ResNet rebuilt for onnxruntime (igate.identity.dlib_onnx) against dlib itself.

The equivalence proof: on every face MediaPipe finds in the shared data (29 in the 30
photos of images/*, 25 on every 8th frame of the test video) and on the demo's cast (Grace
Hopper from matplotlib, the astronaut from skimage), the descriptor of the same dlib chip
from onnxruntime and from dlib-bin has cosine >= 0.9999 (measured over those 56 faces:
min 0.99999994; raw descriptors differ by at most ~3e-7), so the calibrated tau_on 0.95 /
tau_off 0.93 carry over unchanged.

Cost: the ONNX graph is built once per session into a temporary cache (~1 s); the photo
equivalence test pays dlib-bin's ~100 ms per face (600 ms at load 23) for 31 faces (~5 s
idle, 13 s at load 10, 24 s at load 23); the video one is marked slow (13 s at load 10); the
onnx checker test ~4-7 s (it parses the 22 MB graph); the rest is < 4 s each.
"""

from __future__ import annotations

import json
import logging
import os
from pathlib import Path

import cv2
import numpy as np
import pytest

from shared_testdata import MEDIAPIPE_WARNINGS

from igate.identity import dlib_onnx
from igate.identity.embedder import EmbedderModelError, EmbedderSpec

MIN_COSINE = 0.9999


@pytest.fixture(scope="session")
def onnx_cache(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("dlib_onnx_cache")
    dlib_onnx.ensure_onnx(cache_dir=d)
    return d


@pytest.fixture(scope="session")
def onnx_embedder(onnx_cache):
    return dlib_onnx.DlibOnnxEmbedder(cache_dir=onnx_cache)


@pytest.fixture(scope="session")
def dat_bytes() -> bytes:
    return dlib_onnx.dlib_model_path().read_bytes()


def test_reader_finds_dlibs_anet_type(dat_bytes):
    net = dlib_onnx.read_dlib_resnet(dat_bytes)
    kinds = [layer.kind for layer in net.layers]
    # 29 conv layers (1 stem + 14 residual blocks of 2), each followed by an affine_
    assert kinds.count("con") == 29 and kinds.count("affine") == 29
    assert kinds.count("add") == 14 and kinds.count("skip") == 4 and kinds.count("avgpool") == 4
    assert kinds[0] == "input" and kinds[-1] == "fc"
    # dlib's input normalisation, read from the file: the means of input_rgb_image_sized
    assert net.input_means == pytest.approx((122.782, 117.001, 104.298), abs=1e-4)
    stem = net.layers[1]
    assert stem.weights.shape == (32, 3, 7, 7) and stem.stride == (2, 2) and stem.pad == (0, 0)
    fc = net.layers[-1]
    assert fc.weights.shape == (256, 128) and fc.bias is None  # fc_no_bias<128>
    # stride-2 convs pad 0, stride-1 3x3 convs pad 1 (dlib's con_ default)
    convs = [layer for layer in net.layers if layer.kind == "con"][1:]
    assert {(c.stride, c.pad) for c in convs} == {((1, 1), (1, 1)), ((2, 2), (0, 0))}


def test_reader_refuses_damaged_files(dat_bytes):
    with pytest.raises(dlib_onnx.DlibFormatError, match="end of file"):
        dlib_onnx.read_dlib_resnet(dat_bytes[: len(dat_bytes) // 2], name="half.dat")
    with pytest.raises(dlib_onnx.DlibFormatError, match="trailing bytes"):
        dlib_onnx.read_dlib_resnet(dat_bytes + b"\x01\x00", name="long.dat")
    with pytest.raises(dlib_onnx.DlibFormatError, match="loss_metric"):
        dlib_onnx.read_dlib_resnet(b"\x01\x01\x01\x05hello" + dat_bytes[20:], name="other.dat")
    # the shape predictor is a dlib file too, but not this network
    import face_recognition_models as frm

    sp = Path(frm.pose_predictor_five_point_model_location()).read_bytes()
    with pytest.raises(dlib_onnx.DlibFormatError):
        dlib_onnx.read_dlib_resnet(sp, name="shape_predictor.dat")


def test_hand_written_protobuf_passes_onnx_checker(onnx_cache):
    onnx = pytest.importorskip("onnx")
    build = dlib_onnx.ensure_onnx(cache_dir=onnx_cache)
    model = onnx.load_from_string(build.model_bytes)
    onnx.checker.check_model(model, full_check=True)
    assert [i.name for i in model.graph.input] == [dlib_onnx.INPUT_NAME]
    assert [o.name for o in model.graph.output] == [dlib_onnx.OUTPUT_NAME]
    assert model.opset_import[0].version == dlib_onnx.ONNX_OPSET
    conv = [n for n in model.graph.node if n.op_type == "Conv"]
    assert len(conv) == 29  # each affine_ folded into its con_


def test_cache_is_reused_verified_and_rebuilt_when_tampered(tmp_path, caplog):
    first = dlib_onnx.ensure_onnx(cache_dir=tmp_path)
    assert first.built_now and Path(first.onnx_path).is_file()
    meta = json.loads(Path(first.onnx_path).with_suffix(".json").read_text())
    assert meta["source_sha256"] == first.source_sha256 == dlib_onnx.sha256_bytes(
        dlib_onnx.dlib_model_path().read_bytes())
    assert meta["onnx_sha256"] == first.onnx_sha256 == dlib_onnx.sha256_bytes(Path(first.onnx_path).read_bytes())
    again = dlib_onnx.ensure_onnx(cache_dir=tmp_path)
    assert not again.built_now and again.onnx_sha256 == first.onnx_sha256
    # one flipped byte in the cached graph: detected by its hash, rebuilt, same bytes again
    data = bytearray(Path(first.onnx_path).read_bytes())
    data[len(data) // 2] ^= 0xFF
    Path(first.onnx_path).write_bytes(bytes(data))
    with caplog.at_level(logging.INFO, logger="igate.identity.dlib_onnx"):
        rebuilt = dlib_onnx.ensure_onnx(cache_dir=tmp_path)
    assert rebuilt.built_now and rebuilt.onnx_sha256 == first.onnx_sha256
    assert "rebuilding" in caplog.text
    assert dlib_onnx.sha256_bytes(Path(first.onnx_path).read_bytes()) == first.onnx_sha256


def test_build_is_deterministic_and_pinned(onnx_cache, tmp_path):
    """The installed .dat builds to the pinned graph; a cached file whose sidecar was
    rewritten to match a substituted graph is still refused (the pin, not the sidecar)."""
    build = dlib_onnx.ensure_onnx(cache_dir=onnx_cache)
    assert dlib_onnx.KNOWN_BUILDS.get(build.source_sha256) == build.onnx_sha256
    first = dlib_onnx.ensure_onnx(cache_dir=tmp_path)
    onnx_path = Path(first.onnx_path)
    meta_path = onnx_path.with_suffix(".json")
    fake = b"not the graph"
    onnx_path.write_bytes(fake)
    meta = json.loads(meta_path.read_text())
    meta["onnx_sha256"] = dlib_onnx.sha256_bytes(fake)
    meta_path.write_text(json.dumps(meta))
    again = dlib_onnx.ensure_onnx(cache_dir=tmp_path)
    assert again.built_now and again.onnx_sha256 == build.onnx_sha256


def test_unwritable_cache_builds_in_memory(tmp_path):
    blocker = tmp_path / "not_a_dir"
    blocker.write_text("a file where the cache directory should be")
    build = dlib_onnx.ensure_onnx(cache_dir=blocker / "igate")
    assert build.built_now and build.onnx_path == "" and build.model_bytes
    assert dlib_onnx.sha256_bytes(build.model_bytes) == build.onnx_sha256


def test_onnx_descriptor_equals_dlib_on_synthetic_chips(onnx_embedder, dlib_embedder):
    """Raw descriptors (before normalisation), chips of noise and flat colour: the network
    itself, independent of any face."""
    rng = np.random.default_rng(7)
    chips = [rng.integers(0, 256, (150, 150, 3), dtype=np.uint8) for _ in range(3)]
    chips += [np.full((150, 150, 3), v, np.uint8) for v in (0, 128, 255)]
    onnx_raw = onnx_embedder.raw_descriptors(np.stack(chips))
    for chip, got in zip(chips, onnx_raw):
        ref = np.asarray(dlib_embedder._net.compute_face_descriptor(chip))
        assert np.abs(got - ref).max() < 1e-4, np.abs(got - ref).max()
    # a batch gives the rows of single calls
    single = np.concatenate([onnx_embedder.raw_descriptors(c[None]) for c in chips])
    assert np.abs(single - onnx_raw).max() < 1e-5


def _photo_faces(face_detector, shared_data):
    """(label, rgb image, detection) for every face MediaPipe finds in images/* (29 faces)."""
    from face_helpers import load_bgr

    out = []
    for p in sorted((shared_data / "images").rglob("*")):
        if p.suffix.lower() not in (".jpg", ".jpeg", ".png"):
            continue
        bgr = load_bgr(p)
        for k, d in enumerate(face_detector.detect_image(bgr)):
            out.append((f"{p.relative_to(shared_data)}#{k}", cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB), d))
    return out


def _video_faces(face_detector, shared_data, *, every_n: int = 8):
    """Every face on every 8th frame of the shared test video (25 faces)."""
    import av

    out = []
    with av.open(str(shared_data / "videos" / "gesture_recognizer_test_video.mp4")) as c:
        for i, fr in enumerate(c.decode(video=0)):
            if i % every_n:
                continue
            bgr = fr.to_ndarray(format="bgr24")
            for k, d in enumerate(face_detector.detect_image(bgr, seq=i)):
                out.append((f"video@{i}#{k}", cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB), d))
    return out


def _assert_equivalent(faces, onnx_embedder, dlib_embedder) -> None:
    worst = (2.0, "")
    for label, rgb, det in faces:
        chip = dlib_embedder.prepare(rgb, det)  # the same dlib chip for both implementations
        ref = dlib_embedder.embed_chips(chip[None])[0]
        got = onnx_embedder.embed_chips(chip[None])[0]
        worst = min(worst, (float(np.dot(ref, got)), label))
    assert worst[0] >= MIN_COSINE, f"cosine(onnx, dlib) {worst[0]:.7f} on {worst[1]}"


@MEDIAPIPE_WARNINGS
def test_equivalence_on_every_shared_photo_face_and_the_demo_cast(
    face_detector, shared_data, grace_hopper_bgr, astronaut_bgr, onnx_embedder, dlib_embedder
):
    """31 faces: dlib-bin's ~100 ms each (~4 s idle, ~10 s at load 10)."""
    faces = _photo_faces(face_detector, shared_data)
    assert len(faces) >= 25
    for name, bgr in (("grace_hopper", grace_hopper_bgr), ("astronaut", astronaut_bgr)):
        dets = face_detector.detect_image(bgr)
        assert dets, f"no face found on {name}"
        faces += [(name, cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB), d) for d in dets]
    _assert_equivalent(faces, onnx_embedder, dlib_embedder)


@pytest.mark.slow
@MEDIAPIPE_WARNINGS
def test_equivalence_on_the_shared_video_faces(face_detector, shared_data, onnx_embedder, dlib_embedder):
    """25 faces on sampled frames, plus decoding and detecting 195 frames (~15 s at load 10)."""
    faces = _video_faces(face_detector, shared_data)
    assert len(faces) >= 20
    _assert_equivalent(faces, onnx_embedder, dlib_embedder)


@MEDIAPIPE_WARNINGS
def test_enrolment_template_and_score_carry_over(face_detector, grace_hopper_bgr, astronaut_bgr,
                                                 onnx_embedder, dlib_embedder):
    """The demo's decision, both ways: Grace Hopper's template from one implementation
    scores her above tau_on and the astronaut below tau_off with the other."""
    from igate.config import Config

    tau_on, tau_off = Config().identity.thresholds()
    g_rgb = cv2.cvtColor(grace_hopper_bgr, cv2.COLOR_BGR2RGB)
    a_rgb = cv2.cvtColor(astronaut_bgr, cv2.COLOR_BGR2RGB)
    g_det = max(face_detector.detect_image(grace_hopper_bgr), key=lambda d: d.area_frac)
    a_det = max(face_detector.detect_image(astronaut_bgr), key=lambda d: d.area_frac)
    flipped = np.ascontiguousarray(g_rgb[:, ::-1])
    gf_det = max(face_detector.detect_image(np.ascontiguousarray(grace_hopper_bgr[:, ::-1])), key=lambda d: d.area_frac)
    for enrol, score in ((dlib_embedder, onnx_embedder), (onnx_embedder, dlib_embedder)):
        template = enrol.embed(g_rgb, g_det)
        assert float(np.dot(template, score.embed(flipped, gf_det))) >= tau_on
        assert float(np.dot(template, score.embed(a_rgb, a_det))) < tau_off


def test_spec_backend_selection_and_manifest(onnx_cache, tmp_path, monkeypatch, caplog):
    from igate.config import Config, load_config

    cfg = load_config(overrides=[f"identity.dlib.cache_dir={onnx_cache}"])
    spec = EmbedderSpec.from_config(cfg.identity)
    assert spec.dlib_backend == "onnx" and Config().identity.dlib.backend == "onnx"
    assert spec == EmbedderSpec(cache_dir=str(onnx_cache))
    res = spec.resolved()
    built = dlib_onnx.ensure_onnx(cache_dir=onnx_cache)
    assert res.model_sha256 == built.onnx_sha256 and res.model_path == built.onnx_path
    info = spec.manifest_info()
    assert info["implementation"] == "onnxruntime" and info["onnx_sha256"] == built.onnx_sha256
    assert info["model_sha256"] == built.source_sha256 and info["name"] == "dlib"
    emb = res.build()
    assert type(emb).__name__ == "DlibOnnxEmbedder" and emb.implementation == "onnxruntime"
    ref = EmbedderSpec(dlib_backend="dlib")
    assert ref.manifest_info()["implementation"] == "dlib" and "onnx_sha256" not in ref.manifest_info()
    assert emb.embedder_id == "dlib_resnet_v1/aligned5"  # shared with dlib-bin: the same descriptors

    # The build fails (here: the .dat is not dlib's ResNet): dlib-bin, with the reason logged.
    bad = tmp_path / "bad.dat"
    bad.write_bytes(b"\x01\x01\x01\x03abc")
    monkeypatch.setattr(dlib_onnx, "dlib_model_path", lambda: bad)
    with caplog.at_level(logging.WARNING, logger="igate.identity.embedder"):
        fell = EmbedderSpec(cache_dir=str(tmp_path / "c")).resolved()
    assert fell.dlib_backend == "dlib" and "falling back to dlib-bin" in caplog.text and "bad.dat" in caplog.text
    caplog.clear()
    with caplog.at_level(logging.WARNING, logger="igate.identity.embedder"):
        emb2 = EmbedderSpec(cache_dir=str(tmp_path / "c")).build()
    assert emb2.implementation == "dlib" and "falling back" in caplog.text
    # A spec pinned by a resolving parent never switches implementation silently.
    monkeypatch.undo()
    with pytest.raises(EmbedderModelError, match="expected 0000"):
        EmbedderSpec(cache_dir=str(onnx_cache), model_sha256="0" * 64).build()


def test_worker_resolves_the_backend_in_the_parent(onnx_cache):
    from igate.config import load_config
    from igate.identity.worker import EmbedderWorker

    fast = EmbedderWorker.from_config(load_config(overrides=[f"identity.dlib.cache_dir={onnx_cache}"]).identity)
    assert fast.spec.uses_dlib_onnx and fast.spec.model_sha256 == dlib_onnx.ensure_onnx(cache_dir=onnx_cache).onnx_sha256
    assert fast.max_faces == 8 and fast.job_budget_ms == 150.0
    slow = EmbedderWorker.from_config(load_config(overrides=["identity.dlib.backend=dlib"]).identity, size_jobs=False)
    assert not slow.spec.uses_dlib_onnx and slow.job_budget_ms == 0.0 and slow.faces_per_job() == 8


def _faces(n: int, *, t: float):
    from igate.perception.types import FaceDetection

    kp = np.full((6, 2), 0.5)
    # n faces in a row, the first the largest
    return [FaceDetection((0.05 + 0.11 * i, 0.4, 0.1 - 0.005 * i, 0.1 - 0.005 * i), kp, 0.9, 1, t, 640, 480)
            for i in range(n)]


def test_job_size_follows_the_measured_cost_per_face():
    from igate.clock import ManualClock
    from igate.identity.worker import EmbedderWorker

    w = EmbedderWorker(EmbedderSpec(dlib_backend="dlib"), max_faces=8, job_budget_ms=150.0, clock=ManualClock())
    assert w.faces_per_job() == 1  # nothing measured yet: one face first
    for cost, n in ((12.0, 8), (18.75, 8), (40.0, 3), (100.0, 1), (400.0, 1)):
        w.face_cost_ms = cost
        assert w.faces_per_job() == n, cost
    assert len(w.select_faces(_faces(8, t=1.0), now=1.1)) == 1 and w.stats.faces_beyond_max == 7
    unsized = EmbedderWorker(EmbedderSpec(dlib_backend="dlib"), max_faces=8, job_budget_ms=0.0, clock=ManualClock())
    unsized.face_cost_ms = 400.0
    assert unsized.faces_per_job() == 8


def test_faces_take_turns_least_recently_embedded_first():
    """8 faces, 3 per job: every face is embedded within 3 jobs, the largest first."""
    from igate.clock import ManualClock
    from igate.identity.worker import EmbedderWorker

    w = EmbedderWorker(EmbedderSpec(dlib_backend="dlib"), max_faces=8, job_budget_ms=150.0, clock=ManualClock())
    w.face_cost_ms = 50.0  # -> 3 faces per job
    seen: list[list[int]] = []
    for k in range(3):
        now = 1.0 + 0.2 * k
        faces = _faces(8, t=now - 0.03)
        chosen = w.select_faces(faces, now=now)
        seen.append(sorted(faces.index(c) for c in chosen))
        w._note_embedded(chosen, now=now)  # what a dispatch records
    assert seen[0] == [0, 1, 2]  # no history: the largest
    assert seen[1] == [3, 4, 5] and seen[2] == [0, 6, 7]  # then the others, then round again
    assert sorted({i for job in seen for i in job}) == list(range(8))


def test_env_cache_dir(monkeypatch, tmp_path):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    assert dlib_onnx.default_cache_dir() == tmp_path / "igate"
    monkeypatch.delenv("XDG_CACHE_HOME")
    assert dlib_onnx.default_cache_dir() == Path(os.path.expanduser("~")) / ".cache" / "igate"
