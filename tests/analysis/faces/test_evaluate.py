"""Face-verification evaluation and gate calibration: metrics on known scores, then a
real run (video positives vs HaGRID impostors) with the on-disk cache."""

from __future__ import annotations

import json

import numpy as np
import pytest

from igate.config import Config, IdentityConfig
from igate.analysis.faces.calibrate import calibrate_tau_on
from igate.identity.embedder import EmbedderSpec
from igate.analysis.faces.evaluate import (
    EvaluationError,
    Item,
    build_template,
    collect_items,
    embed_items,
    evaluate_faces,
    evaluate_scores,
    replay_gate,
)
from igate.analysis.faces.scan import scan_for_template


def items(n, name="x"):
    return [Item(f"{name}{i}.jpg") for i in range(n)]


def test_metrics_on_known_scores():
    rng = np.random.default_rng(0)
    genuine = list(rng.uniform(0.94, 0.99, 200))
    genuine[50:53] = [0.90, 0.91, 0.96]  # a dip: two frames below tau_off then recovery
    genuine[100] = None  # a failure to acquire
    impostor = list(rng.uniform(0.70, 0.935, 1000)) + [None] * 10
    rep = evaluate_scores(items(200), genuine, items(1010, "i"), impostor, tau_on=0.95, tau_off=0.93, k=3, embedder_id="t")
    assert rep.counts == {"genuine_probes": 200, "genuine_scored": 199, "impostor_probes": 1010, "impostor_scored": 1000}
    assert rep.fta["genuine"]["k"] == 1 and rep.fta["impostor"]["k"] == 10
    assert rep.fnmr_at_fmr["0.01"]["resolved"] and rep.fnmr_at_fmr["0.001"]["resolved"]
    assert not rep.fnmr_at_fmr["0.0001"]["resolved"] and rep.fnmr_at_fmr["0.0001"]["needs_impostors"] == 10000
    lo, hi = rep.fnmr_at_fmr["0.01"]["ci95"]
    assert lo <= rep.fnmr_at_fmr["0.01"]["rate"] <= hi
    assert rep.at_deployed["fmr"]["k"] == 0 and rep.at_deployed["rule_of_three_fmr_bound"] == pytest.approx(3e-3)
    g = np.array([s for s in genuine if s is not None])
    fnmr = np.mean(g < 0.95)
    assert rep.at_deployed["fnmr"]["rate"] == pytest.approx(fnmr)
    assert rep.at_deployed["frr_system"] == pytest.approx(1 / 200 + (199 / 200) * fnmr)
    rows = {r["condition"].split(",")[0] + r["condition"][-10:]: r for r in rep.table_iv}
    assert len(rep.table_iv) == 4 and all(r["frames"] == 199 for r in rep.table_iv)
    per_dep, gate_dep = rep.table_iv[2], rep.table_iv[3]
    assert "deployed" in per_dep["condition"] and gate_dep["condition"].startswith("through the gate")
    assert per_dep["frr"] == pytest.approx(fnmr)
    assert gate_dep["frr"] < per_dep["frr"]  # hysteresis holds through sub-tau_on frames
    h = rep.hysteresis
    assert h["mode_switches_per_100_genuine_frames"]["gate"] < h["mode_switches_per_100_genuine_frames"]["per_frame"]
    assert h["impostor_frames_authorized"]["gate"]["k"] == 0
    assert h["handover_impostor_frames_authorized"] == 2  # k - 1 impostor frames before closing
    assert [r["n_impostor"] for r in rep.eer_growth][-1] == 1000
    assert rows  # the table's rows are addressable by condition
    json.dumps(rep.to_dict())


def test_replay_gate_uses_video_times_and_absence():
    a = replay_gate([0.99, None, None, 0.99], [0.0, 1.0, 2.5, 3.0], tau_on=0.95, tau_off=0.93, k=3, absence_close_s=2.0)
    assert a == [True, True, False, True]


def test_evaluate_scores_needs_both_sets():
    with pytest.raises(EvaluationError, match="genuine and impostor"):
        evaluate_scores(items(2), [None, None], items(1), [0.5], tau_on=0.95, tau_off=0.93)


def test_calibrate_tau_on_for_a_target_fmr():
    rng = np.random.default_rng(1)
    imp = rng.uniform(0.6, 0.95, 1000)
    gen = rng.uniform(0.9, 1.0, 300)
    cal = calibrate_tau_on(gen, imp, target_fmr=1e-2, gap=0.02)
    assert cal.resolved and cal.fmr <= 1e-2 and np.sum(imp >= cal.tau_on) == 10
    assert cal.tau_off == pytest.approx(cal.tau_on - 0.02)
    assert cal.fnmr == pytest.approx(np.mean(gen < cal.tau_on))
    assert cal.fnmr_ci95[0] <= cal.fnmr <= cal.fnmr_ci95[1]
    # 1e-4 cannot be measured with 1000 impostors: zero-false-match threshold + rule of 3
    un = calibrate_tau_on(gen, imp, target_fmr=1e-4, gap=0.02)
    assert not un.resolved and un.fmr == 0.0 and un.tau_on > imp.max() and un.fmr_bound == pytest.approx(3e-3)
    assert un.config_overrides("dlib")[0].startswith("identity.dlib.tau_on=")
    with pytest.raises(EvaluationError):
        calibrate_tau_on([], imp, target_fmr=1e-2, gap=0.02)


def test_collect_items_errors(tmp_path):
    with pytest.raises(EvaluationError, match="does not exist"):
        collect_items(tmp_path / "nope")
    (tmp_path / "a.txt").write_text("x")
    with pytest.raises(EvaluationError, match="expected a folder"):
        collect_items(tmp_path / "a.txt")


def test_real_evaluation_in_process_with_cache(shared_data, tmp_path):
    """Video positives (every 16th frame; enrolled on the head) vs 10 HaGRID photos."""
    video = shared_data / "videos" / "gesture_recognizer_test_video.mp4"
    hagrid = shared_data / "images" / "hagrid_sample" / "call"
    cfg = Config(identity=IdentityConfig(enrol_n=5))
    cache = tmp_path / "cache"
    rep = evaluate_faces(video, hagrid, cfg=cfg, cache_dir=cache, workers=1, frame_step=16, progress=False)
    assert rep.cache == {"cached": 0, "computed": 13 + 10}
    assert rep.n_enrol == 5 and rep.counts["genuine_probes"] == 13 - 5
    assert rep.counts["impostor_scored"] >= 8
    assert rep.eer == 0.0 and max(rep.impostor) < 0.95 <= min(rep.genuine)
    again = evaluate_faces(video, hagrid, cfg=cfg, cache_dir=cache, workers=1, frame_step=16, progress=False)
    assert again.cache == {"cached": 23, "computed": 0}
    assert again.genuine == rep.genuine and again.impostor == rep.impostor
    # the template never reaches the cache or the report directory
    probes, _ = embed_items(collect_items(video, frame_step=16), EmbedderSpec(), cache_dir=cache, workers=1, progress=False)
    tpl, _ = build_template(probes, n=5, embedder_id="dlib_resnet_v1/aligned5", min_face_px=40, min_score=0.6, min_sharpness=10.0)
    out = tmp_path / "report"
    files = rep.write(out)
    assert {f.name for f in files} >= {"report.json", "scores.csv", "table_iv.md", "det.png", "hist.png", "eer_growth.png"}
    assert scan_for_template(out, [tpl.vector]) == []
    assert scan_for_template(cache, [tpl.vector]) == []
    # ...while the cache does hold evaluation-image embeddings (what it is for)
    assert scan_for_template(cache, [probes[0].faces.embeddings[0]])


@pytest.mark.slow
def test_real_evaluation_with_two_worker_processes(shared_data, tmp_path):
    video = shared_data / "videos" / "gesture_recognizer_test_video.mp4"
    neg = [shared_data / "images" / "hagrid_sample", shared_data / "images" / "mediapipe_samples"]
    rep = evaluate_faces(video, neg, cfg=Config(), cache_dir=tmp_path, workers=2, frame_step=4, progress=False)
    assert rep.cache["computed"] == rep.counts["genuine_probes"] + rep.n_enrol + rep.counts["impostor_probes"]
    assert rep.n_enrol == 20 and rep.counts["impostor_scored"] >= 18
    assert rep.at_deployed["fmr"]["k"] == 0 and rep.hysteresis["impostor_frames_authorized"]["gate"]["k"] == 0
    assert rep.table_iv[3]["frr"] <= 0.2


def test_repeated_items_are_embedded_once_and_fanned_out(shared_data, tmp_path):
    """A probe listed twice (e.g. a video that is both enrolment source and a sweep mark)
    is computed once and every slot gets it, in order (it used to be dropped)."""
    video = shared_data / "videos" / "gesture_recognizer_test_video.mp4"
    items = collect_items(video, frame_step=64)  # frames 0, 64, 128, 192
    probes, counters = embed_items(items + items[::-1], EmbedderSpec(), cache_dir=None, workers=1, progress=False)
    assert counters == {"cached": 0, "computed": 4}
    assert [p.item for p in probes] == items + items[::-1]
    for a, b in zip(probes[:4], probes[4:][::-1]):
        assert np.array_equal(a.faces.embeddings, b.faces.embeddings)
