"""Bad input through the real CLI (``python -m igate ...`` in a subprocess).

Malformed configuration, model artifacts (truncated, wrong hash, wrong dimension,
a pickle that must never be loaded), corrupt video files, and empty or truncated
run directories for report / check / audit.  Each must give a clear message that
names the input, a non-zero exit, and no traceback.
"""

from __future__ import annotations

import os
import pickle
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

GOLDEN = Path(__file__).resolve().parents[1] / "analysis" / "golden" / "rundirs" / "golden_rule"


def igate(*args: str, cwd: Path, timeout_s: float = 180.0) -> subprocess.CompletedProcess[str]:
    env = dict(os.environ, PYTHONWARNINGS="ignore")
    return subprocess.run([sys.executable, "-m", "igate", *args], capture_output=True, text=True,
                          cwd=cwd, timeout=timeout_s, env=env)


def assert_clean_failure(r: subprocess.CompletedProcess[str], *fragments: str) -> None:
    both = r.stdout + r.stderr
    assert r.returncode != 0, both[-2000:]
    assert "Traceback" not in both, both[-4000:]
    for f in fragments:
        assert f in both, f"{f!r} not in output: {both[-2000:]}"


@pytest.fixture(scope="module")
def video(shared_data) -> Path:
    return shared_data / "videos" / "gesture_recognizer_test_video.mp4"


@pytest.fixture(scope="module")
def artifact(tmp_path_factory) -> tuple[Path, str, Path]:
    """A valid 63-D 'image' artifact, its SHA-256, and a forged copy whose metadata
    claims the 42-D 'kinivi2d' variant (a wrong dimension for its parameters)."""
    import json

    from igate.gesture.artifact import save_artifact
    from igate.gesture.svm import SvmModel, train_svm

    d = tmp_path_factory.mktemp("art")
    rng = np.random.default_rng(0)
    X = rng.normal(size=(60, 63))
    y = np.array(["UP", "DOWN", "none"] * 20)
    path = d / "valid.npz"
    digest = save_artifact(path, SvmModel.from_pipeline(train_svm(X, y)),
                           metadata={"feature_variant": "image", "training_data_sha256": "ab" * 32})
    with np.load(path, allow_pickle=False) as npz:
        arrays = {k: npz[k] for k in npz.files}
    meta = json.loads(str(arrays["metadata_json"][()]))
    meta.update(feature_variant="kinivi2d", feature_dim=42)
    arrays["metadata_json"] = np.array(json.dumps(meta))
    forged = d / "wrongdim.npz"
    np.savez(forged, **arrays)
    return path, digest, forged


# --------------------------------------------------------------------------- configuration


@pytest.mark.parametrize("text, fragment", [
    ("[identity\nk = 3\n", "bad.toml"),  # not TOML
    ("[identity]\nk = 'three'\n", "identity.k"),  # wrong type
    ("[identity]\nk = 0\n", "identity.k"),  # out of range
    ("[nosuchsection]\nx = 1\n", "nosuchsection"),  # unknown section
    ("[link]\nvideo_watchdog_s = -1\n", "link.video_watchdog_s"),
])
def test_malformed_configuration(tmp_path: Path, text: str, fragment: str) -> None:
    cfg = tmp_path / "bad.toml"
    cfg.write_text(text)
    r = igate("config", "show", "--config", str(cfg), cwd=tmp_path)
    assert_clean_failure(r, fragment)
    assert r.returncode == 2 and r.stderr.startswith("igate: error:")


def test_config_file_that_is_binary(tmp_path: Path) -> None:
    cfg = tmp_path / "bin.toml"
    cfg.write_bytes(bytes(range(256)) * 4)
    assert_clean_failure(igate("config", "show", "--config", str(cfg), cwd=tmp_path), "bin.toml")


# --------------------------------------------------------------------------- model artifacts


def _fly_svm(tmp_path: Path, video: Path, model: Path, *extra: str) -> subprocess.CompletedProcess[str]:
    return igate("fly", "--drone", "none", "--camera", str(video), "--headless", "--classifier", "svm",
                 "--model", str(model), *extra, "--set", f"run.runs_dir={str(tmp_path / 'runs')!r}", cwd=tmp_path)


def test_artifact_truncated(tmp_path: Path, video: Path, artifact) -> None:
    src, _, _ = artifact
    bad = tmp_path / "truncated.npz"
    bad.write_bytes(src.read_bytes()[: src.stat().st_size // 2])
    assert_clean_failure(_fly_svm(tmp_path, video, bad), "truncated.npz")
    assert not (tmp_path / "runs").exists() or not any((tmp_path / "runs").iterdir())  # refused before arming


def test_artifact_wrong_hash(tmp_path: Path, video: Path, artifact) -> None:
    src, digest, _ = artifact
    r = _fly_svm(tmp_path, video, src, "--model-sha256", "0" * 64)
    assert_clean_failure(r, "0" * 16, "does not match")


def test_artifact_wrong_dimension(tmp_path: Path, video: Path, artifact) -> None:
    _, _, forged = artifact
    assert_clean_failure(_fly_svm(tmp_path, video, forged), "wrongdim.npz", "dimension")


class _Payload:
    """Unpickling this creates a file: proof of loading if the file exists afterwards."""

    def __init__(self, target: str) -> None:
        self.target = target

    def __reduce__(self):
        return (open, (self.target, "w"))


@pytest.mark.parametrize("form", ["raw_pickle", "npz_object_array"])
def test_pickle_artifact_is_never_loaded(tmp_path: Path, video: Path, form: str) -> None:
    marker = tmp_path / "PWNED"
    path = tmp_path / f"{form}.npz"
    if form == "raw_pickle":
        path.write_bytes(pickle.dumps(_Payload(str(marker))))
    else:  # a well-formed npz whose member is a pickled object array
        with zipfile.ZipFile(path, "w") as z:
            import io

            buf = io.BytesIO()
            np.save(buf, np.array([_Payload(str(marker))], dtype=object), allow_pickle=True)
            z.writestr("support_vectors.npy", buf.getvalue())
    # the payload works: unpickling it here really creates the marker ...
    probe = tmp_path / "probe"
    pickle.loads(pickle.dumps(_Payload(str(probe))))
    assert probe.exists()
    # ... and through the CLI it is refused without being unpickled
    assert_clean_failure(_fly_svm(tmp_path, video, path), path.name)
    assert not marker.exists(), "the pickle payload ran"


# --------------------------------------------------------------------------- video files


@pytest.mark.parametrize("kind", ["random_bytes", "truncated", "empty"])
def test_corrupt_video_file(tmp_path: Path, video: Path, kind: str) -> None:
    bad = tmp_path / f"{kind}.mp4"
    if kind == "random_bytes":
        bad.write_bytes(np.random.default_rng(1).bytes(200_000))
    elif kind == "truncated":
        bad.write_bytes(video.read_bytes()[:4096])
    else:
        bad.write_bytes(b"")
    r = igate("fly", "--drone", "none", "--camera", str(bad), "--headless",
              "--set", f"run.runs_dir={str(tmp_path / 'runs')!r}", cwd=tmp_path)
    assert_clean_failure(r, bad.name)
    r = igate("enrol", str(bad), cwd=tmp_path)
    assert_clean_failure(r, bad.name)


# --------------------------------------------------------------------------- run directories


def _run_variants(tmp_path: Path) -> dict[str, Path]:
    out = {}
    empty = tmp_path / "empty_run"
    empty.mkdir()
    out["empty"] = empty
    t = tmp_path / "truncated_run"
    shutil.copytree(GOLDEN, t)
    data = (t / "frames.csv").read_bytes()
    (t / "frames.csv").write_bytes(data[: len(data) // 2 + 7])  # cut mid-row
    (t / "decisions.csv").write_bytes(b"")
    out["truncated"] = t
    m = tmp_path / "no_manifest_run"
    shutil.copytree(GOLDEN, m)
    (m / "manifest.json").unlink()
    out["no_manifest"] = m
    j = tmp_path / "bad_manifest_run"
    shutil.copytree(GOLDEN, j)
    (j / "manifest.json").write_text('{"config": {"identity": ')
    out["bad_manifest"] = j
    f = tmp_path / "a_file_run"
    f.write_text("not a directory")
    out["file"] = f
    return out


@pytest.mark.parametrize("variant", ["empty", "truncated", "no_manifest", "bad_manifest", "file"])
def test_report_check_audit_on_broken_run_dirs(tmp_path: Path, variant: str) -> None:
    run = _run_variants(tmp_path)[variant]
    for args in (("report", str(run), "--out", str(tmp_path / "rep")), ("check", str(run)),
                 ("audit", "golden", str(run))):
        r = igate(*args, cwd=tmp_path)
        assert_clean_failure(r, run.name)


# --------------------------------------------------------------------------- a full disk in flight


@pytest.mark.slow
def test_a_full_disk_in_flight_lands_with_one_error(tmp_path: Path, monkeypatch) -> None:
    """Issue 18 item 8: ENOSPC on frames.csv (and on summary.json's temporary file) once the
    aircraft is airborne over the emulator.  run_fly must land it, record an ``error`` event,
    raise one RunLogError naming the file (the CLI prints it as one line: tests/cli/
    test_bad_input.py) and leave no summary.json.tmp.  Enrolment (20 dlib crops within
    identity.enrol_timeout_s) runs first, so a contended machine gets the reduced time scale
    of tests/load_scale.py; cost ~40 s idle (connect, enrol, takeoff, land), x1/speed."""
    import errno

    import igate.runlog.writer as writer
    from faults_rig import SessionRig, executions, grounded_at_end

    from igate.runlog.writer import RunLogError

    full = {"on": False}
    real_open = open

    def disk_open(path, mode="r", *a, **kw):
        fh = real_open(path, mode, *a, **kw)
        name, real_write = Path(path).name, fh.write

        def write(data):
            if full["on"] and name in ("frames.csv", "summary.json.tmp"):
                raise OSError(errno.ENOSPC, "No space left on device")
            return real_write(data)

        fh.write = write
        return fh

    from load_scale import load_time_scale

    from igate.clock import SYSTEM_CLOCK, ScaledClock

    monkeypatch.setattr(writer, "open", disk_open, raising=False)
    speed = load_time_scale()
    rig = SessionRig(tmp_path / "runs", max_duration_s=120.0,
                     clock=SYSTEM_CLOCK if speed == 1.0 else ScaledClock(speed)).start(timeout_s=120.0 / speed)
    try:
        rig.wait_airborne()
        full["on"] = True
        rig._thread.join(timeout=rig.real_s(60.0))
    finally:
        try:
            rig.finish()
        except AssertionError:
            pass  # run_fly raised (expected): judged below
    assert isinstance(rig.error, RunLogError), repr(rig.error)
    assert "frames.csv" in str(rig.error) and "No space left on device" in str(rig.error)
    assert "\n" not in str(rig.error)
    assert executions(rig.emu, "land") == 1 and grounded_at_end(rig.emu, wait_s=rig.real_s(3.0))
    (run,) = [p for p in (tmp_path / "runs").iterdir() if p.is_dir()]
    assert not (run / "summary.json.tmp").exists()
    events = (run / "events.csv").read_text(encoding="utf-8")
    assert ",error," in events and "frames.csv" in events
