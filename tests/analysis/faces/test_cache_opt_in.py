"""Issue 18 item 6: the face-embedding cache is opt-in.

``igate calibrate-gate`` and ``igate eval faces`` used to write the operator's embeddings to
./.igate-cache/face_embeddings.sqlite (mode 0644) by default, even when the command failed.
Now nothing is written unless ``--cache-dir DIR`` is given; then the file is 0600, the
directory 0700, and one line says what was written.  In-process through the console
script's entry (``igate.cli.main.main``), real detector and dlib on the rendered fixtures.
Cost: the two judged tests embed every probe again (no cache, by design): ~35-40 s each at
load average 20 on the 2 cores, so they are slow-marked; the refusal test is ~1 s.
"""

from __future__ import annotations

import os
import stat
from pathlib import Path

import pytest

from igate.cli.main import main


def _tree(root: Path) -> set[str]:
    return {str(p.relative_to(root)) for p in root.rglob("*")}


@pytest.fixture()
def sandbox(tmp_path, monkeypatch):
    home, cwd = tmp_path / "home", tmp_path / "cwd"
    home.mkdir()
    cwd.mkdir()
    # The per-user cache keeps its usual place outside the sandboxed HOME: it holds dlib's
    # network *weights* as an ONNX graph (igate.identity.dlib_onnx, CC0, not biometric) and
    # onnxruntime's own folder; what must not appear anywhere here is biometric.
    monkeypatch.setenv("XDG_CACHE_HOME", os.environ.get("XDG_CACHE_HOME") or os.path.expanduser("~/.cache"))
    monkeypatch.setenv("HOME", str(home))
    # matplotlib's font cache (not IGate's, not biometric) would land in a fresh HOME
    monkeypatch.setenv("MPLCONFIGDIR", str(tmp_path / "mpl"))
    monkeypatch.chdir(cwd)
    return home, cwd


def _calibrate(rendered_eval, *extra: str) -> list[str]:
    return ["calibrate-gate", "--operator", str(rendered_eval["positives"][0]),
            "--impostors", str(rendered_eval["negatives"]), "--target-fmr", "0.1",
            "--set", "identity.enrol_n=3", *extra]


@pytest.mark.slow
def test_without_cache_dir_nothing_is_written(rendered_eval, sandbox, capsys) -> None:
    home, cwd = sandbox
    assert main(_calibrate(rendered_eval)) == 0
    err = capsys.readouterr().err
    assert _tree(home) == set() and _tree(cwd) == set()
    assert "embedding cache" not in err
    # eval faces too, writing only its report where --out says
    out = home.parent / "report"
    assert main(["eval", "faces", "--positives", str(rendered_eval["positives"][0]), "--negatives",
                 str(rendered_eval["negatives"]), "--workers", "1", "--out", str(out),
                 "--set", "identity.enrol_n=3"]) == 0
    assert _tree(home) == set() and _tree(cwd) == set()
    assert not any("sqlite" in p for p in _tree(out))


@pytest.mark.slow
def test_with_cache_dir_the_file_is_0600_and_one_line_says_so(rendered_eval, sandbox, capsys) -> None:
    home, cwd = sandbox
    cache = cwd / "my-cache"
    assert main(_calibrate(rendered_eval, "--cache-dir", str(cache))) == 0
    err = capsys.readouterr().err
    db = cache / "face_embeddings.sqlite"
    assert stat.S_IMODE(db.stat().st_mode) == 0o600
    assert stat.S_IMODE(cache.stat().st_mode) == 0o700
    lines = [ln for ln in err.splitlines() if "embedding cache written" in ln]
    assert len(lines) == 1 and str(db) in lines[0] and "mode 600" in lines[0] and "biometric" in lines[0]
    assert _tree(home) == set()
    # a pre-existing, world-readable cache file is tightened on open
    os.chmod(db, 0o644)
    assert main(_calibrate(rendered_eval, "--cache-dir", str(cache))) == 0
    assert stat.S_IMODE(db.stat().st_mode) == 0o600


def test_an_unwritable_cache_dir_is_one_line(rendered_eval, sandbox, capsys) -> None:
    home, cwd = sandbox
    (cwd / "f").write_text("x")
    rc = main(_calibrate(rendered_eval, "--cache-dir", str(cwd / "f" / "cache")))
    err = capsys.readouterr().err
    assert rc == 2 and "Traceback" not in err
    assert [ln for ln in err.splitlines() if "error:" in ln] == [
        ln for ln in err.splitlines() if ln.startswith("igate: error: --cache-dir")]
