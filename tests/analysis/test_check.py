"""igate check: passes on the golden runs; every perturbation fails and names its figure and rows."""

from __future__ import annotations

import hashlib
import importlib.util
import io
import json
from pathlib import Path

import pytest

from igate.analysis.check import CheckError, check_run, main_check
from igate.errors import UserError
from igate.runlog import RunLogError


def _load_golden_module(name: str):
    path = Path(__file__).parent / "golden" / f"{name}.py"
    spec = importlib.util.spec_from_file_location(f"_golden_{name}", path)
    mod = importlib.util.module_from_spec(spec)
    assert spec.loader is not None
    spec.loader.exec_module(mod)
    return mod


T = _load_golden_module("tools")


@pytest.fixture
def g(tmp_path):
    root = T.golden_copy(tmp_path)
    return root, root / "rundirs" / "golden_rule", root / "rundirs" / "golden_svm"


def _fails(run, **kw):
    rep = check_run(run, **kw)
    assert not rep.ok, "the perturbed run passed the check"
    return rep


# --------------------------------------------------------------------------- golden passes


def test_golden_rule_passes():
    out = io.StringIO()
    assert main_check(T.RULE, out=out) == 0, out.getvalue()
    text = out.getvalue()
    assert "PASS" in text
    # hands every 2nd of 21 consumed frames (0, 2, ..., 20) and faces every 4th (0, 4, ..., 20)
    assert "hands ran on 11/21 frames (configured every 2)" in text
    assert "faces ran on 6/21 frames (configured every 4)" in text
    assert "1 duplicate frame row(s) ignored" in text


def test_golden_svm_passes_with_its_preregistration():
    rep = check_run(T.SVM, prereg=T.PREREG)
    assert rep.ok, [f.line() for f in rep.failures]
    assert "prereg" in rep.checks_run
    assert "hands ran on 12/12 frames (configured every 1)" in rep.notes


def test_golden_files_are_reproducible(tmp_path):
    """The committed golden runs are exactly what make_golden.py writes."""
    make = _load_golden_module("make_golden")
    make.main(tmp_path)
    committed = sorted(p.relative_to(T.GOLDEN) for p in T.GOLDEN.rglob("*")
                       if p.is_file() and p.suffix != ".py" and "__pycache__" not in p.parts)
    fresh = sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*") if p.is_file())
    assert committed == fresh
    for rel in committed:
        assert (T.GOLDEN / rel).read_bytes() == (tmp_path / rel).read_bytes(), f"{rel} differs: rerun make_golden.py"


# --------------------------------------------------------------------------- mutations

# golden_rule frames.csv data rows: k = 0..6 are rows 1..7, row 8 duplicates k = 6, k = 7..20 are rows 9..22.


def test_wrong_classifier_hash_fails(g):
    _, _, svm = g
    T.edit_manifest(svm, lambda m: m["classifier"].update(model_sha256="ab" * 32))
    rep = _fails(svm)
    assert "manifest.classifier.model_sha256" in rep.figures()
    assert "config.gesture.model_sha256" in rep.figures()  # the config pin no longer agrees either


def test_tampered_model_file_fails(g):
    root, _, svm = g
    (root / "models" / "gesture_svm.bin").write_bytes(b"a different model\n")
    rep = _fails(svm)
    [f] = [f for f in rep.failures if f.figure == "manifest.classifier.model_sha256"]
    assert "hashes to" in f.message


def test_wrong_embedder_hash_fails(g):
    _, rule, _ = g
    T.edit_manifest(rule, lambda m: m["embedder"].update(model_sha256="cd" * 32))
    assert "manifest.embedder.model_sha256" in _fails(rule).figures()


def test_absent_model_file_is_a_note_not_a_failure(g):
    root, _, svm = g
    (root / "models" / "gesture_svm.bin").unlink()
    rep = check_run(svm)
    assert rep.ok
    assert any("not on this machine" in n for n in rep.notes)


def test_svm_without_model_hash_fails(g):
    _, _, svm = g
    T.edit_manifest(svm, lambda m: m["classifier"].update(model_sha256=None))
    assert "manifest.classifier.model_sha256" in _fails(svm).figures()


def test_classifier_named_vs_latency_column(g):
    """The manifest says svm, but the frames carry the rule's latency column."""
    _, rule, _ = g
    T.edit_manifest(rule, lambda m: (m["classifier"].update(name="svm"), m["config"]["gesture"].update(classifier="svm")))
    rep = _fails(rule)
    by_fig = {f.figure: f for f in rep.failures}
    # a hand reached the classifier on k = 4, 6, 8, ..., 16: rows 5, 7, 10, 12, 14, 16, 18
    assert by_fig["frames.svm_ms"].rows == (5, 7, 10, 12, 14, 16, 18)
    assert by_fig["frames.rule_ms"].rows == (5, 7, 10, 12, 14, 16, 18)


def test_config_classifier_disagrees_with_manifest(g):
    _, rule, _ = g
    T.edit_manifest(rule, lambda m: m["config"]["gesture"].update(classifier="svm"))
    assert "config.gesture.classifier" in _fails(rule).figures()


def test_embedder_crop_disagrees_with_config(g):
    _, rule, _ = g
    T.edit_manifest(rule, lambda m: m["embedder"].update(crop="padded"))
    assert "manifest.embedder.crop" in _fails(rule).figures()


@pytest.mark.parametrize("column,value", [
    ("hand_ms", "21.0"), ("rule_ms", "0.05"), ("gesture", "UP"), ("n_hands", "1"),
])
def test_throttled_hand_column_filled_where_hands_did_not_run(g, column, value):
    _, rule, _ = g
    T.set_cell(rule, "frames", 1, column, value)  # k = 1: hands did not run (odd consumed index)
    [f] = [f for f in _fails(rule).failures if f.figure == f"frames.{column}"]
    assert f.check == "throttling" and f.rows == (2,)


def test_throttled_face_column_filled_where_faces_did_not_run(g):
    _, rule, _ = g
    T.set_cell(rule, "frames", 2, "face_ms", "12.0")  # k = 2: 2 % 4 != 0
    [f] = [f for f in _fails(rule).failures if f.figure == "frames.face_ms"]
    assert f.rows == (3,)


def test_embed_submitted_where_faces_did_not_run(g):
    _, rule, _ = g
    T.set_cell(rule, "frames", 5, "embed_submitted", "1")  # k = 5
    assert "frames.embed_submitted" in _fails(rule).figures()


def test_stage_that_ran_without_cost_fails(g):
    _, rule, _ = g
    T.set_cell(rule, "frames", 2, "hand_ms", "")  # k = 2 ran Hands
    [f] = [f for f in _fails(rule).failures if f.figure == "frames.hand_ms"]
    assert f.rows == (3,)


def test_throttling_ratio_differs_from_config(g):
    _, rule, _ = g
    T.edit_manifest(rule, lambda m: m["config"]["perception"].update(hands_every_n=4))
    [f] = [f for f in _fails(rule).failures if f.figure == "frames.hands_ran"]
    # hands ran on k = 2, 6, 10, 14, 18, which are not multiples of 4: rows 3, 7, then k + 2 = 12, 16, 20
    assert f.rows == (3, 7, 12, 16, 20)


def test_hands_ran_flag_flipped(g):
    svm = g[2]
    T.set_cell(svm, "frames", 4, "hands_ran", "0")  # every frame must run Hands with hands_every_n = 1
    figs = _fails(svm).figures()
    assert "frames.hands_ran" in figs and "frames.hand_ms" in figs


def test_consumed_index_gap_fails(g):
    _, rule, _ = g
    T.set_cell(rule, "frames", 3, "consumed_index", "4")
    [f] = [f for f in _fails(rule).failures if f.figure == "frames.consumed_index"]
    assert f.rows == (4,)


@pytest.mark.parametrize("table,column,figure", [
    ("decisions", "camera_to_command_ms", "decisions.camera_to_command_ms"),
    ("frames", "frame_age_ms", "frames.frame_age_ms"),
    ("commands", "transmit_wait_ms", "commands.transmit_wait_ms"),
    ("commands", "rc_jitter_ms", "commands.rc_jitter_ms"),
])
def test_latencies_shifted_ten_percent_fail(g, table, column, figure):
    _, rule, _ = g
    T.scale_column(rule, table, column, 1.1)
    [f] = [f for f in _fails(rule).failures if f.figure == figure]
    assert f.check == "time_definitions" and f.rows


def test_decision_t_rx_disagrees_with_its_frame(g):
    _, rule, _ = g
    T.edit_table(rule, "decisions", lambda rows: rows[3].update(t_rx="4.35", camera_to_command_ms=repr((4.313 - 4.35) * 1000)))
    [f] = [f for f in _fails(rule).failures if f.figure == "decisions.t_rx"]
    assert f.rows == (4,)


def test_schema_version_in_manifest(g):
    _, rule, _ = g
    T.edit_manifest(rule, lambda m: m.update(schema_version=99))
    rep = _fails(rule)
    assert [f.figure for f in rep.failures] == ["manifest.schema_version"]


def test_schema_json_columns_disagree(g):
    _, rule, _ = g
    p = rule / "schema.json"
    doc = json.loads(p.read_text())
    doc["tables"]["frames"] = [c for c in doc["tables"]["frames"] if c["name"] != "svm_ms"]
    p.write_text(json.dumps(doc))
    assert "schema.json.tables.frames" in _fails(rule).figures()


def test_extra_csv_column_fails(g):
    _, rule, _ = g
    header, rows = T.read_rows(rule / "events.csv")
    T.write_rows(rule / "events.csv", header + ["colour"], rows)
    assert "events.csv header" in _fails(rule).figures()


def test_truncated_table_names_file_and_row(g):
    _, rule, _ = g
    p = rule / "commands.csv"
    p.write_bytes(p.read_bytes()[:-7])  # the last row (land, row 64) loses its end: a killed writer
    [f] = [f for f in _fails(rule).failures if f.figure == "commands.csv"]
    assert f.rows == (64,) and "row 64 (line 65) is incomplete" in f.message


# --------------------------------------------------------------------------- preregistration


def test_prereg_file_modified_fails(g, tmp_path):
    root, _, svm = g
    p = tmp_path / "prereg_edited.md"
    p.write_bytes(T.PREREG.read_bytes() + b"edited after the flight\n")
    [f] = [f for f in _fails(svm, prereg=p).failures if f.check == "prereg"]
    assert f.figure == "manifest.prereg_sha256"


def test_prereg_naming_another_model_fails(g, tmp_path):
    _, _, svm = g
    p = tmp_path / "prereg_other.md"
    p.write_text("model_sha256: " + "ef" * 32 + "\n")
    T.edit_manifest(svm, lambda m: m.update(prereg_sha256=hashlib.sha256(p.read_bytes()).hexdigest()))
    rep = _fails(svm, prereg=p)
    assert [f.figure for f in rep.failures] == ["manifest.classifier.model_sha256"]


def test_prereg_without_model_line_fails(g, tmp_path):
    _, _, svm = g
    p = tmp_path / "prereg_none.md"
    p.write_text("primary_metric: accuracy\n")
    T.edit_manifest(svm, lambda m: m.update(prereg_sha256=hashlib.sha256(p.read_bytes()).hexdigest()))
    assert "prereg.model_sha256" in _fails(svm, prereg=p).figures()


def test_prereg_given_but_manifest_has_none(g):
    _, rule, _ = g
    assert "manifest.prereg_sha256" in _fails(rule, prereg=T.PREREG).figures()


def test_unreadable_prereg_is_a_user_error(g, tmp_path):
    _, _, svm = g
    with pytest.raises(CheckError, match="prereg_missing.md"):
        check_run(svm, prereg=tmp_path / "prereg_missing.md")


# --------------------------------------------------------------------------- unreadable runs


def test_missing_manifest_names_the_file(g):
    _, rule, _ = g
    (rule / "manifest.json").unlink()
    with pytest.raises(RunLogError, match=r"manifest\.json: missing"):
        main_check(rule, out=io.StringIO())


def test_corrupt_row_names_file_and_row(g):
    _, rule, _ = g
    T.set_cell(rule, "frames", 4, "frame_age_ms", "fast")
    with pytest.raises(RunLogError, match=r"frames\.csv: row 5 \(line 6\), column 'frame_age_ms': 'fast' is not float"):
        check_run(rule)


def test_row_with_missing_cells_names_file_and_row(g):
    _, rule, _ = g
    p = rule / "events.csv"
    lines = p.read_text().splitlines()
    lines[2] = "5.0,video_reconnect"
    p.write_text("\n".join(lines) + "\n")
    with pytest.raises(RunLogError, match=r"events\.csv: row 2 \(line 3\) has 2 cells; expected 3"):
        check_run(rule)


def test_table_truncated_before_header(g):
    _, rule, _ = g
    (rule / "narrator.csv").write_bytes(b"t_decision,t_log")
    with pytest.raises(RunLogError, match=r"narrator\.csv: truncated before the header line"):
        check_run(rule)


def test_errors_are_user_errors():
    assert issubclass(RunLogError, UserError) and issubclass(CheckError, UserError)
