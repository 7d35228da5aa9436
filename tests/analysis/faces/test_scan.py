"""scan_for_template finds planted template/embedding leaks and passes a clean directory."""

from __future__ import annotations

import gzip
import json

import numpy as np
import pytest

from igate.analysis.faces.scan import scan_for_template


@pytest.fixture()
def vectors():
    rng = np.random.default_rng(7)
    v = rng.normal(size=(4, 128))
    return (v / np.linalg.norm(v, axis=1, keepdims=True)).astype(np.float32)


def clean_run_dir(root, rng):
    """A run-like directory: JSONL records, a CSV of other floats, binary noise, a manifest."""
    (root / "frames.jsonl").write_text(
        "\n".join(json.dumps({"seq": i, "gate_score": float(rng.uniform(0.8, 1.0)), "age_s": 0.12}) for i in range(200))
    )
    other = rng.normal(size=(50, 128)).astype(np.float32)
    np.save(root / "other_embeddings.npy", other)  # other people's embeddings are not leaks
    (root / "landmarks.csv").write_text("\n".join(",".join(f"{x:.6f}" for x in row) for row in rng.uniform(0, 1, (100, 42))))
    (root / "noise.bin").write_bytes(rng.bytes(200_000))
    (root / "manifest.json").write_text(json.dumps({"identity": {"tau_on": 0.95, "tau_off": 0.93, "k": 3}}))


def test_clean_directory_has_no_findings(tmp_path, vectors):
    clean_run_dir(tmp_path, np.random.default_rng(0))
    assert scan_for_template(tmp_path, vectors) == []


@pytest.mark.parametrize(
    "name,writer",
    [
        ("npy_f32", lambda p, v: np.save(p / "t.npy", v[0])),
        ("raw_f64", lambda p, v: (p / "t.bin").write_bytes(b"\x01\x02\x03" + v[1].astype("<f8").tobytes())),
        ("slice_f32_misaligned", lambda p, v: (p / "t.bin").write_bytes(b"xy" + v[2][40:50].astype("<f4").tobytes() + b"z")),
        ("npz", lambda p, v: np.savez(p / "t.npz", a=v[3])),
        ("npz_compressed", lambda p, v: np.savez_compressed(p / "t.npz", a=v[3])),
        ("gz", lambda p, v: (p / "t.gz").write_bytes(gzip.compress(v[0].astype("<f8").tobytes()))),
        ("repr", lambda p, v: (p / "log.txt").write_text("template=" + repr(v[1]))),
        ("str", lambda p, v: (p / "log.txt").write_text(f"E_auth {v[1]}")),
        ("pct4", lambda p, v: (p / "log.txt").write_text(" ".join("%.4f" % x for x in v[2][10:20]))),
        ("pct6_csv", lambda p, v: (p / "r.csv").write_text("a,b\n" + ",".join("%.6f" % x for x in v[0]))),
        ("json", lambda p, v: (p / "m.json").write_text(json.dumps({"tpl": [float(x) for x in v[3]]}))),
        ("g_format", lambda p, v: (p / "log.txt").write_text(";".join(f"{x:g}" for x in v[1][:9]))),
    ],
)
def test_planted_leaks_are_found(tmp_path, vectors, name, writer):
    clean_run_dir(tmp_path, np.random.default_rng(0))
    (tmp_path / "sub").mkdir()
    writer(tmp_path / "sub", vectors)
    findings = scan_for_template(tmp_path, vectors)
    assert findings, name
    assert all("sub" in f for f in findings), findings


def test_seven_components_or_lower_precision_are_not_reported(tmp_path, vectors):
    (tmp_path / "a.bin").write_bytes(vectors[0][:7].astype("<f4").tobytes())
    (tmp_path / "b.txt").write_text(" ".join("%.2f" % x for x in vectors[0]))
    (tmp_path / "c.txt").write_text(" ".join("%.4f" % x for x in vectors[0][:7]))
    assert scan_for_template(tmp_path, vectors) == []


def test_bad_arguments(tmp_path, vectors):
    with pytest.raises(NotADirectoryError):
        scan_for_template(tmp_path / "missing", vectors)
    with pytest.raises(ValueError):
        scan_for_template(tmp_path, [np.ones(3)])
