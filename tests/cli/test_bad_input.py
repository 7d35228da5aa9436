"""Issue 18 items 8 and 9: each bad input is one line naming it, a non-zero exit, no traceback,
and nothing "accepted but wrong".  In-process through ``igate.cli.main.main`` (the console
script's own entry): an exception escaping ``main`` fails the test, whatever its type."""

from __future__ import annotations

import csv
import errno
import io
import json
import math
import shutil
import zipfile
from pathlib import Path

import numpy as np
import pytest

from igate.cli.main import main

GOLDEN = Path(__file__).resolve().parents[1] / "analysis" / "golden" / "rundirs" / "golden_rule"
NOT_UTF8 = b"\xff\xfe\x80\x81 not utf-8\n"


def igate(capsys, *args: str) -> tuple[int, str]:
    """Run the CLI in-process; return (exit status, stderr+stdout).  No catch-all here."""
    capsys.readouterr()
    rc = main(list(args))
    out = capsys.readouterr()
    return rc, out.err + out.out


def refused(capsys, *args: str, names: str, expect: str = "") -> str:
    rc, text = igate(capsys, *args)
    assert rc != 0, text[-1500:]
    assert "Traceback" not in text
    errors = [ln for ln in text.splitlines() if "error:" in ln]
    assert len(errors) == 1, text[-1500:]
    assert names in errors[0], (names, errors[0])
    assert expect in errors[0], (expect, errors[0])
    return errors[0]


@pytest.fixture()
def cwd(tmp_path, monkeypatch) -> Path:
    monkeypatch.chdir(tmp_path)
    return tmp_path


@pytest.fixture()
def kinivi(shared_data, tmp_path) -> Path:
    d = tmp_path / "kinivi"
    shutil.copytree(shared_data / "landmarks" / "notbowen_tello7", d)
    return d / "keypoint.csv"


def _golden_copy(tmp_path: Path, name: str = "run") -> Path:
    d = tmp_path / name
    shutil.copytree(GOLDEN, d)
    return d


# --------------------------------------------------------------------------- item 8: files


def test_non_utf8_csv_to_dataset_import_and_train(capsys, cwd, kinivi) -> None:
    good = kinivi.read_bytes()
    kinivi.write_bytes(NOT_UTF8)
    refused(capsys, "dataset", "import", str(kinivi), "--out", str(cwd / "s.npz"), names="keypoint.csv", expect="UTF-8")
    refused(capsys, "train", str(kinivi), "--out", str(cwd / "m.npz"), names="keypoint.csv", expect="UTF-8")
    kinivi.write_bytes(good)
    labels = kinivi.with_name("keypoint_classifier_label.csv")
    labels.write_bytes(NOT_UTF8)
    refused(capsys, "dataset", "import", str(kinivi), "--out", str(cwd / "s.npz"), names="label", expect="UTF-8")


@pytest.mark.parametrize("cmd", ["dataset-import", "train", "demo"])
def test_out_on_an_unwritable_path(capsys, cwd, kinivi, cmd) -> None:
    blocker = cwd / "a_file"
    blocker.write_text("x")
    bad = str(blocker / "sub" / "out.npz")  # below a regular file: unwritable even for root
    if cmd == "dataset-import":
        refused(capsys, "dataset", "import", str(kinivi), "--out", bad, names="--out", expect="a_file")
    elif cmd == "train":
        refused(capsys, "train", str(kinivi), "--out", bad, names="--out", expect="a_file")
    else:
        refused(capsys, "demo", "--out", str(blocker / "runs"), names="--out", expect="writable")
    assert blocker.read_text() == "x"


def test_demo_out_naming_an_existing_file(capsys, cwd, monkeypatch) -> None:
    started = []
    import igate.emulator.local as local

    monkeypatch.setattr(local, "start_local_emulator", lambda **kw: started.append(kw))
    f = cwd / "runs.txt"
    f.write_text("keep me")
    refused(capsys, "demo", "--out", str(f), names="runs.txt", expect="not a directory")
    assert f.read_text() == "keep me" and not started


def test_demo_classifier_cnn_is_refused_before_the_emulator_starts(capsys, cwd, monkeypatch) -> None:
    started = []
    import igate.emulator.local as local

    monkeypatch.setattr(local, "start_local_emulator", lambda **kw: started.append(kw))
    refused(capsys, "demo", "--classifier", "cnn", "--out", str(cwd / "runs"), names="--classifier 'cnn'",
            expect="'rule' or 'svm'")
    assert not started and not (cwd / "runs").exists()


@pytest.mark.parametrize("damaged", ["summary.json", "decisions.csv"])
def test_non_utf8_run_files_to_report_check_audit_replay(capsys, cwd, damaged) -> None:
    run = _golden_copy(cwd)
    (run / damaged).write_bytes(NOT_UTF8)
    for args in (("report", str(run), "--out", str(cwd / "rep")), ("check", str(run)), ("audit", "golden", str(run)),
                 ("replay", str(run), "--runs-dir", str(cwd / "replays"))):
        refused(capsys, *args, names=damaged)
    assert not (cwd / "replays").exists() or not any((cwd / "replays").iterdir())


def test_binary_trials_and_holds_files(capsys, cwd, shared_data) -> None:
    blob = cwd / "blob.bin"
    blob.write_bytes(bytes(range(256)) * 8)
    video = shared_data / "videos" / "gesture_recognizer_test_video.mp4"
    refused(capsys, "fly", "--drone", "none", "--camera", str(video), "--headless", "--trials", str(blob),
            "--set", f"run.runs_dir={str(cwd / 'runs')!r}", names="blob.bin", expect="--trials")
    assert not (cwd / "runs").exists()
    refused(capsys, "eval", "gesture", "--holds", str(blob), "--out", str(cwd / "eg"), names="blob.bin")


def _forge_artifact(src: Path, dst: Path, *, meta: dict | None = None, extra: dict | None = None,
                    compressed: bool = False) -> Path:
    with np.load(src, allow_pickle=False) as npz:
        arrays = {k: npz[k] for k in npz.files}
    m = json.loads(str(arrays["metadata_json"][()]))
    m.update(meta or {})
    arrays["metadata_json"] = np.array(json.dumps(m))
    arrays.update(extra or {})
    (np.savez_compressed if compressed else np.savez)(dst, **arrays)
    return dst


@pytest.fixture(scope="module")
def svm_artifact(tmp_path_factory) -> Path:
    from igate.gesture.artifact import save_artifact
    from igate.gesture.svm import SvmModel, train_svm

    d = tmp_path_factory.mktemp("art")
    rng = np.random.default_rng(0)
    X = rng.normal(size=(60, 63))
    y = np.array(["UP", "DOWN", "none"] * 20)
    path = d / "valid.npz"
    save_artifact(path, SvmModel.from_pipeline(train_svm(X, y)), metadata={"feature_variant": "scale_invariant"})
    return path


def _fly_model(capsys, cwd: Path, model: Path, shared_data: Path, **kw) -> str:
    video = shared_data / "videos" / "gesture_recognizer_test_video.mp4"
    return refused(capsys, "fly", "--drone", "none", "--camera", str(video), "--headless", "--classifier", "svm",
                   "--model", str(model), "--set", f"run.runs_dir={str(cwd / 'runs')!r}", **kw)


def test_model_metadata_feature_variant_as_a_list(capsys, cwd, svm_artifact, shared_data) -> None:
    bad = _forge_artifact(svm_artifact, cwd / "listvariant.npz", meta={"feature_variant": ["image"]})
    _fly_model(capsys, cwd, bad, shared_data, names="listvariant.npz", expect="feature variant")


# --------------------------------------------------------------------------- item 9: accepted but wrong


def test_mirror_left_given_as_a_string_is_refused(capsys, cwd, svm_artifact, shared_data) -> None:
    bad = _forge_artifact(svm_artifact, cwd / "mirror.npz", meta={"mirror_left": "false"})
    _fly_model(capsys, cwd, bad, shared_data, names="mirror.npz", expect="mirror_left 'false'")


@pytest.mark.filterwarnings("ignore:Duplicate name")  # the oversized member repeats a real one
def test_model_arrays_are_bounded(capsys, cwd, svm_artifact, shared_data) -> None:
    from igate.gesture.artifact import MAX_ARTIFACT_ARRAY_BYTES

    # 1.5 GB of zeros in a ~1.5 MB file: refused from the archive's directory, never allocated
    n = 3 * MAX_ARTIFACT_ARRAY_BYTES // 8
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z:
        with np.load(svm_artifact, allow_pickle=False) as npz:
            for k in npz.files:
                b = io.BytesIO()
                np.save(b, npz[k])
                z.writestr(f"{k}.npy", b.getvalue())
        with z.open("support_vectors.npy", "w", force_zip64=True) as fh:  # a duplicate, oversized member
            hdr = io.BytesIO()
            np.lib.format.write_array_header_1_0(hdr, {"descr": "<f8", "fortran_order": False, "shape": (n,)})
            fh.write(hdr.getvalue())
            zeros = bytes(1 << 20)
            for _ in range(n * 8 // len(zeros)):
                fh.write(zeros)
    big = cwd / "big.npz"
    big.write_bytes(buf.getvalue())
    assert big.stat().st_size < 2 * MAX_ARTIFACT_ARRAY_BYTES // 8
    _fly_model(capsys, cwd, big, shared_data, names="big.npz", expect="refusing more than")
    extra = _forge_artifact(svm_artifact, cwd / "extra.npz", extra={"payload": np.zeros(10)})
    _fly_model(capsys, cwd, extra, shared_data, names="extra.npz", expect="payload.npy")


@pytest.mark.parametrize("value", ["-1", "nan", "0", "inf"])
def test_fly_duration_must_be_positive_and_finite(capsys, cwd, value) -> None:
    refused(capsys, "fly", "--drone", "none", "--camera", "x.mp4", "--duration", value, names=f"--duration {float(value)!r}",
            expect="seconds above 0")


def test_capture_per_class_zero(capsys, cwd) -> None:
    refused(capsys, "capture", "x.mp4", "--out", str(cwd / "s.npz"), "--per-class", "0", names="--per-class 0")


@pytest.mark.parametrize("args, names", [
    (("--idr-interval-s", "0"), "--idr-interval-s"), (("--idr-interval-s", "-1"), "--idr-interval-s"),
    (("--idr-interval-s", "nan"), "--idr-interval-s"), (("--command-port", "70000"), "--command-port"),
    (("--duration", "-1"), "--duration"), (("--duration", "nan"), "--duration"),
])
def test_emulator_arguments(capsys, cwd, args, names) -> None:
    # refused by the parser: nothing binds (127.0.0.9 is never used by another test)
    refused(capsys, "emulator", "--ip", "127.0.0.9", *args, names=names, expect="expected")


def _write_rows(run: Path, table: str, rows: list[dict]) -> None:
    path = run / f"{table}.csv"
    with open(path, newline="", encoding="utf-8") as fh:
        header = next(csv.reader(fh))
    with open(path, "w", newline="", encoding="utf-8") as fh:
        w = csv.DictWriter(fh, fieldnames=header, lineterminator="\n")
        w.writeheader()
        w.writerows(rows)


def _rows(run: Path, table: str) -> list[dict]:
    with open(run / f"{table}.csv", newline="", encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


def test_check_fails_a_run_with_zero_rows(capsys, cwd) -> None:
    run = _golden_copy(cwd)
    assert igate(capsys, "check", str(run))[0] == 0  # the untouched golden run passes
    for t in ("frames", "decisions"):
        _write_rows(run, t, [])
    rc, text = igate(capsys, "check", str(run))
    assert rc == 1 and "frames.csv: no rows" in text and "decisions.csv: no rows" in text and "Traceback" not in text


def test_report_refuses_t_inf_and_an_unknown_mode(capsys, cwd) -> None:
    run = _golden_copy(cwd, "inf")
    rows = _rows(run, "decisions")
    rows[3]["t"] = "inf"
    _write_rows(run, "decisions", rows)
    refused(capsys, "report", str(run), "--out", str(cwd / "r1"), names="decisions.csv", expect="'inf' is not a finite time")
    run = _golden_copy(cwd, "mode")
    rows = _rows(run, "decisions")
    rows[5]["mode"] = "WARP_DRIVE"
    _write_rows(run, "decisions", rows)
    refused(capsys, "report", str(run), "--out", str(cwd / "r2"), names="decisions.csv", expect="'WARP_DRIVE' is not a mode")


def test_failed_replay_and_fly_on_a_bad_video_leave_no_run_directory(capsys, cwd, shared_data) -> None:
    bad = cwd / "bad.mp4"
    bad.write_bytes(np.random.default_rng(1).bytes(100_000))
    runs = cwd / "runs"
    refused(capsys, "fly", "--drone", "none", "--camera", str(bad), "--headless", "--set",
            f"run.runs_dir={str(runs)!r}", names="bad.mp4")
    assert not runs.exists() or not any(runs.iterdir())
    # a replay that fails half-way (its recorded video changed) leaves no half-written run
    run = _golden_copy(cwd)
    man = json.loads((run / "manifest.json").read_text())
    man.setdefault("biometric_data", {})["raw_video"] = True
    man["recording"] = {"kind": "file", "file": str(bad), "sha256": "0" * 64}
    (run / "manifest.json").write_text(json.dumps(man))
    rc, text = igate(capsys, "replay", str(run), "--runs-dir", str(runs))
    assert rc != 0 and "Traceback" not in text
    assert not runs.exists() or not any(runs.iterdir()), list(runs.iterdir())


# --------------------------------------------------------------------------- a full disk mid-flight


@pytest.mark.slow  # ~30-40 s: the embedder starts and the operator is enrolled from the video first
def test_a_full_disk_mid_flight_is_one_line_an_error_event_and_no_tmp(capsys, cwd, shared_data, monkeypatch) -> None:
    """ENOSPC from the 20th frames row on, and for summary.json's temporary file: the flight
    stops with one line naming the file, the events table records the error, and no
    summary.json.tmp is left.  (Only frames.csv and the summary "fill up", so the error
    event can still be written: on a truly full disk it would be lost, the line is not.)"""
    import igate.runlog.writer as writer

    real_open = open
    state = {"frames": 0}

    def full_open(path, mode="r", *a, **kw):
        fh = real_open(path, mode, *a, **kw)
        name = Path(path).name
        real_write = fh.write

        def write(data):
            if name == "frames.csv":
                state["frames"] += 1
                if state["frames"] > 20:  # the header, then 20 rows fit
                    raise OSError(errno.ENOSPC, "No space left on device")
            elif name == "summary.json.tmp":
                raise OSError(errno.ENOSPC, "No space left on device")
            return real_write(data)

        fh.write = write  # type: ignore[method-assign]
        return fh

    monkeypatch.setattr(writer, "open", full_open, raising=False)
    video = shared_data / "videos" / "gesture_recognizer_test_video.mp4"
    runs = cwd / "runs"
    line = refused(capsys, "fly", "--drone", "none", "--camera", str(video), "--headless", "--set",
                   f"run.runs_dir={str(runs)!r}", names="frames.csv", expect="No space left on device")
    assert line.startswith("igate: error:")
    (run,) = list(runs.iterdir())
    assert not (run / "summary.json.tmp").exists() and not (run / "summary.json").exists()
    events = _rows(run, "events")
    assert any(e["kind"] == "error" and "frames.csv" in e["detail"] for e in events), events
    assert state["frames"] >= 20 and not math.isnan(float(events[-1]["t"]))
