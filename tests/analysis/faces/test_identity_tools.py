"""The identity tools as a new user drives them (issue 19 item 4): early, actionable errors;
an enrolment set with an unusable photo; no self-matches; leave-one-out over identity folders;
an unresolved calibration that recommends nothing; `igate enrol` on a folder of photos."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from igate.analysis.faces import evaluate as ev
from igate.analysis.faces.evaluate import EvaluationError, evaluate_faces
from igate.analysis.faces.loo import leave_one_out
from igate.config import Config, IdentityConfig


def igate(*args: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "igate", *args], capture_output=True, text=True, timeout=600,
                          cwd=cwd)


@pytest.fixture
def no_embedding(monkeypatch):
    def refuse(*a, **k):
        raise AssertionError("embedding started before the input was checked")

    monkeypatch.setattr(ev, "embed_items", refuse)


def test_too_few_positives_fail_before_embedding_and_name_the_fixes(shared_data, no_embedding) -> None:
    call = shared_data / "images" / "hagrid_sample" / "call"
    with pytest.raises(EvaluationError) as e:
        evaluate_faces(call, call, cfg=Config())
    msg = str(e.value)
    assert "10 image(s)" in msg and "--enrol-from" in msg and "identity.enrol_n" in msg and "--leave-one-out" in msg


def test_the_evaluations_take_the_typed_config(shared_data, tmp_path, no_embedding) -> None:
    """evaluate_faces, calibrate_gate and leave_one_out take a Config (or None: the paper's
    defaults); a section passed in its place is named at once, before any embedding."""
    from igate.analysis.faces.calibrate import calibrate_gate

    call = shared_data / "images" / "hagrid_sample" / "call"
    for run in (lambda c: evaluate_faces(call, call, cfg=c), lambda c: calibrate_gate(call, call, cfg=c),
                lambda c: leave_one_out(tmp_path, cfg=c)):
        with pytest.raises(TypeError, match="cfg must be an igate.config.Config .*got IdentityConfig"):
            run(IdentityConfig())
    # the Config's identity section is what is read: the default enrol_n (20) wants more than
    # the 10 images, enrol_n=5 passes the check and reaches the embedding
    with pytest.raises(EvaluationError, match="identity.enrol_n"):
        evaluate_faces(call, call, cfg=None)
    with pytest.raises(AssertionError, match="embedding started"):
        evaluate_faces(call, call, cfg=Config(identity=IdentityConfig(enrol_n=5)))


def test_positives_that_are_enrolment_images_are_refused(shared_data, tmp_path, no_embedding) -> None:
    g = shared_data / "images" / "google_samples"
    copy = tmp_path / "renamed.jpg"  # the same image under another name: caught by content
    shutil.copy(g / "thumbs_up.jpg", copy)
    with pytest.raises(EvaluationError, match="also --enrol-from images"):
        evaluate_faces([copy], shared_data / "images" / "hagrid_sample" / "call",
                       enrol_source=[g / "pointing_up.jpg", g / "thumbs_up.jpg"], cfg=Config())


def test_an_enrolment_photo_without_a_face_is_named_and_skipped(shared_data, tmp_path) -> None:
    g = shared_data / "images" / "google_samples"
    rep = evaluate_faces([g / "thumbs_up.jpg"], shared_data / "images" / "hagrid_sample" / "call",
                         enrol_source=[g / "pointing_up.jpg", g / "thumbs_down.jpg"], cfg=Config(),
                         workers=1, progress=False)
    assert len(rep.enrol_skipped) == 1 and "thumbs_down.jpg (no face found)" in rep.enrol_skipped[0]
    assert rep.counts["genuine_scored"] == 1 and rep.genuine[0] >= 0.95  # the same woman, another photo
    assert any("left out" in line and "thumbs_down" in line for line in rep.summary_lines())


def _identity_folders(shared_data: Path, root: Path) -> Path:
    """One folder per person: the pointing/thumbs-up woman (two photos, plus a renamed copy of one
    to prove a held-out image never enrols its own duplicate), and ten HaGRID people, one each."""
    g = shared_data / "images" / "google_samples"
    (root / "woman").mkdir(parents=True)
    for name in ("pointing_up.jpg", "thumbs_up.jpg"):
        shutil.copy(g / name, root / "woman" / name)
    shutil.copy(g / "pointing_up.jpg", root / "woman" / "copy_of_pointing_up.jpg")
    for i, p in enumerate(sorted((shared_data / "images" / "hagrid_sample" / "call").glob("*.jpg"))):
        (root / f"hagrid{i}").mkdir()
        shutil.copy(p, root / f"hagrid{i}" / p.name)
    return root


def test_leave_one_out_over_identity_folders(shared_data, tmp_path) -> None:
    root = _identity_folders(shared_data, tmp_path / "people")
    rep = leave_one_out(root, cfg=Config(identity=IdentityConfig(enrol_n=20)), workers=1, progress=False)
    woman = rep.leave_one_out["identities"]["woman"]
    assert woman["images"] == 3 and woman["templates"] == 3
    assert rep.counts["genuine_probes"] == 3
    # no self-match: holding out pointing_up leaves its renamed copy out of the template too
    assert max(rep.genuine) < 0.999
    assert min(rep.genuine) >= 0.95 and woman["genuine_accepted"] == 3
    # every other identity's images are impostors against each of the woman's templates
    assert rep.counts["impostor_probes"] == 3 * 10
    assert rep.at_deployed["fmr"]["k"] == 0  # no HaGRID person is accepted at tau_on 0.95
    assert rep.leave_one_out["identities"]["hagrid0"]["templates"] == 0  # one photo: impostor only


def test_leave_one_out_needs_identity_folders(tmp_path) -> None:
    (tmp_path / "only").mkdir()
    with pytest.raises(EvaluationError, match="need at least 2"):
        leave_one_out(tmp_path, cfg=Config(), workers=1, progress=False)


@pytest.mark.slow
def test_unresolved_calibration_recommends_no_threshold(shared_data, tmp_path) -> None:
    g = shared_data / "images" / "google_samples"
    r = igate("calibrate-gate", "--operator", str(g / "thumbs_up.jpg"),
              "--impostors", str(shared_data / "images" / "hagrid_sample" / "call"),
              "--enrol-from", str(g / "pointing_up.jpg"), "--target-fmr", "0.001", "--cache-dir", str(tmp_path / "c"),
              cwd=tmp_path)
    assert r.returncode == 1, r.stderr[-1500:]
    assert '"resolved": false' in r.stdout
    assert "deploy with" not in r.stdout
    assert "unresolved: 10 impostor scores cannot measure FMR 0.001 (need at least 1000)" in r.stderr
    assert "Traceback" not in r.stderr


def test_enrol_from_a_folder_of_photos(shared_data, tmp_path) -> None:
    g = shared_data / "images" / "google_samples"
    photos = tmp_path / "photos"
    photos.mkdir()
    for name in ("pointing_up.jpg", "thumbs_up.jpg", "thumbs_down.jpg"):
        shutil.copy(g / name, photos / name)
    r = igate("enrol", str(photos), cwd=tmp_path)
    assert r.returncode != 0 and "Traceback" not in r.stderr
    line = r.stderr.strip().splitlines()[-1]
    assert "2/20 acceptable crops from 3 frames" in line and "identity.enrol_n=K" in line
    r = igate("enrol", str(photos), "--set", "identity.enrol_n=2", cwd=tmp_path)
    assert r.returncode == 0, r.stderr[-1500:]
    assert "enrolled 2 crops" in r.stdout
    assert "quality: 3 frames seen, 2 accepted, rejected: no_face 1" in r.stdout and "cosine min" in r.stdout
    assert not any(tmp_path.rglob("*.npy")) and not any(tmp_path.rglob("*.sqlite"))  # nothing biometric written
