"""Bootstrap over subjects: labels from folder names, and intervals that widen when a
subject's images are correlated (they share the face), unlike per-image Wilson."""

from __future__ import annotations

import numpy as np
import pytest

from igate.analysis.faces.bootstrap import subject_bootstrap, subjects_from_folders
from igate.analysis.faces.evaluate import EvaluationError, Item, collect_items


def test_subject_labels_from_folder_names(tmp_path):
    import cv2

    img = np.zeros((8, 8, 3), np.uint8)
    for rel in ("lfw/Ada_Lovelace/1.png", "lfw/Ada_Lovelace/2.png", "lfw/Alan_Turing/1.png", "lfw/loose.png", "solo.png"):
        (tmp_path / rel).parent.mkdir(parents=True, exist_ok=True)
        cv2.imwrite(str(tmp_path / rel), img)
    roots = [tmp_path / "lfw", tmp_path / "solo.png"]
    items = collect_items(roots) + [Item(str(tmp_path / "clip.mp4"), 3, 0.1)]
    labels = subjects_from_folders(items, roots + [tmp_path / "clip.mp4"])
    assert labels == ["lfw/Ada_Lovelace", "lfw/Ada_Lovelace", "lfw/Alan_Turing", "lfw/loose", "solo", "clip.mp4"]


def _clustered(rng, n_subjects, per, *, mean, subject_sd, image_sd):
    scores, labels = [], []
    for s in range(n_subjects):
        mu = rng.normal(mean, subject_sd)
        scores += list(rng.normal(mu, image_sd, per))
        labels += [f"s{s}"] * per
    return scores, labels


def test_subject_intervals_are_wider_than_per_image_ones_for_correlated_subjects():
    rng = np.random.default_rng(5)
    # 40 impostor subjects x 25 images: most far below tau_on, a few subjects close to it
    imp, imp_lab = _clustered(rng, 40, 25, mean=0.85, subject_sd=0.04, image_sd=0.01)
    gen, gen_lab = _clustered(rng, 6, 30, mean=0.965, subject_sd=0.01, image_sd=0.01)
    out = subject_bootstrap(gen, gen_lab, imp, imp_lab, tau_on=0.92, n_boot=400, seed=1)
    assert out["n_subjects"] == {"genuine": 6, "impostor": 40} and out["genuine_resampled"]
    fmr = out["fmr"]
    assert fmr["value"] == pytest.approx(np.mean(np.array(imp) >= 0.92))
    assert fmr["value"] > 0  # a few near subjects cross tau_on
    assert fmr["ci"][0] <= fmr["value"] <= fmr["ci"][1]
    # clustering: the subject interval is much wider than the iid per-image Wilson interval
    width = lambda iv: iv[1] - iv[0]  # noqa: E731
    assert width(fmr["ci"]) > 1.5 * width(fmr["wilson_per_image"])
    e = out["eer"]
    assert e["ci"][0] <= e["value"] <= e["ci"][1] + 1e-12
    assert out["fnmr"]["ci"] is not None
    again = subject_bootstrap(gen, gen_lab, imp, imp_lab, tau_on=0.92, n_boot=400, seed=1)
    assert again == out  # deterministic for a seed


def test_one_genuine_subject_is_held_fixed_and_fta_is_skipped():
    rng = np.random.default_rng(2)
    imp, imp_lab = _clustered(rng, 10, 5, mean=0.8, subject_sd=0.05, image_sd=0.01)
    gen = list(rng.normal(0.97, 0.01, 20)) + [None]
    out = subject_bootstrap(gen, ["operator"] * 21, imp, imp_lab, tau_on=0.95, n_boot=50)
    assert not out["genuine_resampled"] and out["fnmr"]["ci"] is None and "held fixed" in out["fnmr"]["note"]
    assert out["n_subjects"]["genuine"] == 1


def test_bootstrap_input_errors():
    with pytest.raises(EvaluationError, match="3 scores but 2 subject labels"):
        subject_bootstrap([0.9, 0.9, 0.9], ["a", "b"], [0.1], ["x"], tau_on=0.5)
    with pytest.raises(EvaluationError, match="no scored probe"):
        subject_bootstrap([None], ["a"], [0.1], ["x"], tau_on=0.5)
    with pytest.raises(EvaluationError, match="n_boot"):
        subject_bootstrap([0.9], ["a"], [0.1], ["x"], tau_on=0.5, n_boot=0)
