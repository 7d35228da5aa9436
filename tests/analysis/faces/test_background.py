"""The background population: arithmetic on known scores, then real detections of
drawn-face posters in the emulator's room (no person in view)."""

from __future__ import annotations

import numpy as np
import pytest
from statsmodels.stats.proportion import proportion_confint

from igate.analysis.faces.background import BackgroundError, BackgroundPopulation, background_population, detection_scores
from igate.analysis.faces.cache import CachedFaces
from igate.identity.enrol import Template
from igate.analysis.faces.evaluate import Item, Probe


def test_mean_sd_interval_and_share_inside():
    pop = BackgroundPopulation.from_scores([0.80, 0.82, 0.84, 0.86, 0.88], n_frames=9)
    assert pop.n_scores == 5 and pop.n_frames == 9 and pop.n_frames_with_detections == 5
    assert pop.mean == pytest.approx(0.84)
    assert pop.sd == pytest.approx(np.std([0.80, 0.82, 0.84, 0.86, 0.88], ddof=1))
    lo, hi = pop.interval
    assert lo == pytest.approx(0.84 - 1.96 * pop.sd) and hi == pytest.approx(0.84 + 1.96 * pop.sd)
    probe = [0.84, 0.95, 0.70, lo + 1e-9, hi + 1e-6]
    assert list(pop.contains(probe)) == [True, False, False, True, False]
    share = pop.share_inside(probe)
    assert (share["k"], share["n"]) == (2, 5) and share["rate"] == pytest.approx(0.4)
    assert share["ci95"] == pytest.approx(list(proportion_confint(2, 5, method="wilson")))
    d = pop.to_dict()
    assert d["note"] is None and d["interval"] == [lo, hi]


def test_a_wider_z_takes_in_more():
    scores = list(np.linspace(0.1, 0.3, 21))
    narrow = BackgroundPopulation.from_scores(scores, n_frames=21, z=1.0)
    wide = BackgroundPopulation.from_scores(scores, n_frames=21, z=3.0)
    probe = np.linspace(0.0, 0.4, 41)
    assert wide.contains(probe).sum() > narrow.contains(probe).sum()


def test_empty_and_single_score_populations_are_undefined():
    empty = BackgroundPopulation.from_scores([], n_frames=40)
    assert not empty.defined and empty.mean is None and empty.interval is None
    assert empty.share_inside([0.5, 0.6]) is None
    assert "no face" in empty.to_dict()["note"]
    one = BackgroundPopulation.from_scores([0.3], n_frames=40)
    assert one.mean == pytest.approx(0.3) and not one.defined and one.to_dict()["note"] == "one score: no spread"
    assert not one.contains([0.3]).any()
    assert BackgroundPopulation.from_scores([0.1, 0.2], n_frames=3).share_inside([]) is None


def test_bad_input_is_a_typed_error():
    with pytest.raises(BackgroundError, match="z must be"):
        BackgroundPopulation.from_scores([0.1, 0.2], n_frames=2, z=0.0)
    with pytest.raises(BackgroundError, match="NaN"):
        BackgroundPopulation.from_scores([0.1, float("nan")], n_frames=2)


def test_every_detection_of_a_person_free_frame_counts():
    rng = np.random.default_rng(3)
    v = rng.normal(size=(4, 8)).astype(np.float32)
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    tpl = Template.from_embeddings(v[:1], embedder_id="t")

    def probe(rows, n_detected):
        e = v[rows] if rows else np.zeros((0, 8), np.float32)
        boxes = tuple((0.0, 0.0, 50.0, 50.0) for _ in rows)
        return Probe(Item("x.png"), CachedFaces(e, boxes, tuple(0.9 for _ in rows), tuple(100.0 for _ in rows), n_detected))

    probes = [probe([1, 2], 2), probe([], 0), probe([3], 1)]
    assert detection_scores(probes[0], tpl).shape == (2,)
    assert detection_scores(probes[1], tpl).shape == (0,)
    pop = background_population(probes, tpl)
    assert (pop.n_frames, pop.n_frames_with_detections, pop.n_scores) == (3, 2, 3)
    expected = [float(v[i] @ v[0]) for i in (1, 2, 3)]
    assert pop.mean == pytest.approx(np.mean(expected), abs=1e-6)


def test_rendered_room_posters_form_the_background_population(rendered_eval):
    """Drawn faces on the wall (no person): MediaPipe fires on them, dlib scores them far
    below tau_off against grace_hopper's template; the empty-room views add nothing."""
    bg = rendered_eval["report"].background
    tau_on, tau_off = rendered_eval["cfg"].identity.thresholds()
    assert bg["n_frames"] == 16  # 6 posters x 2 yaws + 4 empty views
    assert 9 <= bg["n_frames_with_detections"] <= 12  # the empty views never fire
    assert bg["n_scores"] >= bg["n_frames_with_detections"]
    assert bg["sd"] > 0 and bg["interval"][1] < tau_off
    # the operator's genuine scores are never mistaken for background
    assert bg["share_genuine_inside"]["k"] == 0 and bg["share_genuine_inside"]["n"] >= 6
