"""igate audit: the shipped golden claims reproduce; a perturbation of every metric is caught."""

from __future__ import annotations

import importlib.util
import io
from pathlib import Path

import pytest
import yaml

from igate.analysis.audit import audit, evaluate, main_audit
from igate.analysis.claims import ClaimsError, builtin_claims_path, load_claims, parse_claims
from igate.analysis.metrics import DEMO_METRICS, METRICS, RunView
from igate.runlog import RunLogError, load_run

_spec = importlib.util.spec_from_file_location("_golden_tools", Path(__file__).parent / "golden" / "tools.py")
T = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(T)

GOLDEN_CLAIMS = builtin_claims_path("golden")


def _views(root: Path) -> list[RunView]:
    return [RunView(load_run(root / "rundirs" / n)) for n in ("golden_rule", "golden_svm")]


def test_shipped_golden_claims_reproduce():
    out = io.StringIO()
    code = main_audit("golden", [T.RULE, T.SVM], out=out)
    text = out.getvalue()
    assert code == 0, text
    cf = load_claims(GOLDEN_CLAIMS)
    assert f"{len(cf.claims)}/{len(cf.claims)} claims reproduced over 2 run(s)" in text
    assert "FAIL" not in text


def test_golden_claims_cover_every_registered_metric():
    used = {c.metric for c in load_claims(GOLDEN_CLAIMS).claims}
    assert used == set(METRICS) - DEMO_METRICS  # those are pinned in test_demo_metrics.py


# --------------------------------------------------------------------------- one perturbation per metric


def _delete_row(i):
    return lambda rows: rows[:i] + rows[i + 1:]


def _set(i, **cells):
    return lambda rows: rows[i].update(cells)


def _set_where(pred, **cells):
    def fn(rows):
        hit = [r for r in rows if pred(r)]
        assert hit, "mutation matched no row"
        for r in hit:
            r.update(cells)
    return fn


def _append(**cells):
    return lambda rows: rows + [cells]


SCALE = "scale"  # (SCALE, table, column): the column shifted by 10 %

#: metric -> (run, table, mutation); every registered metric needs one (checked below).
MUTATIONS = {
    "camera_to_command_ms": ("golden_rule", SCALE, "decisions", "camera_to_command_ms"),
    "frame_age_ms": ("golden_rule", SCALE, "frames", "frame_age_ms"),
    "transmit_wait_ms": ("golden_rule", SCALE, "commands", "transmit_wait_ms"),
    "rc_jitter_ms": ("golden_rule", SCALE, "commands", "rc_jitter_ms"),
    "decode_ms": ("golden_rule", SCALE, "frames", "decode_ms"),
    "hand_ms": ("golden_rule", SCALE, "frames", "hand_ms"),
    "face_ms": ("golden_rule", SCALE, "frames", "face_ms"),
    "rule_ms": ("golden_rule", SCALE, "frames", "rule_ms"),
    "svm_ms": ("golden_svm", SCALE, "frames", "svm_ms"),
    "embed_ms": ("golden_rule", SCALE, "frames", "embed_ms"),
    "detection_age_ms": ("golden_rule", SCALE, "frames", "detection_age_ms"),
    "similarity": ("golden_rule", SCALE, "frames", "similarity"),
    "narrator_latency_ms": ("golden_rule", SCALE, "narrator", "latency_ms"),
    "battery_pct": ("golden_rule", "telemetry", _set(20, battery_pct="79")),
    "battery_drop_pct": ("golden_rule", "telemetry", _set(20, battery_pct="70")),
    "authorized_share": ("golden_rule", "frames", _set(0, authorized="1")),
    "frames_consumed": ("golden_rule", "frames", _delete_row(3)),
    "consumed_fps": ("golden_rule", "frames", _delete_row(3)),
    "stream_fps": ("golden_rule", "frames", _set_where(lambda r: r["seq"] == "113", dropped_before="3")),
    "video_reconnects": ("golden_rule", "events", _delete_row(1)),
    "fps_battery_r": ("golden_svm", "telemetry",
                      _set_where(lambda r: 20.0 <= float(r["t_rx"]) < 21.0, battery_pct="30")),
    "mode_share": ("golden_rule", "decisions", _set_where(lambda r: r["t"] == "6.5", mode="HOVER")),
    "mode_entered": ("golden_rule", "decisions", _set_where(lambda r: r["t"] == "6.5", mode="HOVER")),
    "search_yaw_coverage_deg": ("golden_rule", "telemetry", _set_where(lambda r: r["t_rx"] == "8.0", yaw_deg="-100")),
    "failsafe_decisions": ("golden_svm", "decisions", _set_where(lambda r: r["t"] == "23.1", battery_pct="16.0")),
    "takeoffs_after_failsafe": ("golden_svm", "commands",
                                _append(t_sent="25.0", channel="sdk", text="takeoff", outcome="ok")),
    "nonzero_gesture_commands_while_unauthorized": (
        "golden_rule", "decisions", _set_where(lambda r: r["seq"] == "109", authorized="0")),
    "hand_readings": ("golden_rule", "frames", _set_where(lambda r: r["seq"] == "107", n_hands="0")),
    "narrator_calls": ("golden_rule", "narrator", _delete_row(4)),
    "narrator_timeouts": ("golden_rule", "narrator", _set(1, timed_out="0")),
    "narrator_guard_rejections": ("golden_rule", "narrator", _set(2, guard_rejected="0")),
    # a trial window moved off the airborne interval (takeoff done at 3.0 s)
    "trial_valid": ("golden_rule", "trials", _set(0, t_start="2.0", t_end="3.5")),
    "trial_passed": ("golden_rule", "trials", _set(1, expected_transition="HOVER->GESTURE")),
    "airborne_s": ("golden_rule", "commands", _set_where(lambda r: r["text"] == "land", t_sent="9.5")),
}


def test_every_metric_has_a_mutation():
    assert set(MUTATIONS) == set(METRICS) - DEMO_METRICS


@pytest.mark.parametrize("metric", sorted(MUTATIONS))
def test_perturbed_run_fails_the_claims_on_that_metric(tmp_path, metric):
    root = T.golden_copy(tmp_path)
    run, *spec = MUTATIONS[metric]
    if spec[0] == SCALE:
        T.scale_column(root / "rundirs" / run, spec[1], spec[2], 1.1)
    else:
        T.edit_table(root / "rundirs" / run, spec[0], spec[1])
    results = audit(load_claims(GOLDEN_CLAIMS), _views(root))
    failed = [r for r in results if not r.ok]
    on_metric = [r for r in failed if r.claim.metric == metric]
    assert on_metric, f"no claim on {metric} failed after perturbing it"
    out = io.StringIO()
    assert main_audit(GOLDEN_CLAIMS, [root / "rundirs" / "golden_rule", root / "rundirs" / "golden_svm"], out=out) == 1
    text = out.getvalue()
    for r in on_metric:
        assert f"FAIL {r.claim.id}: " in text  # the figure is named
    assert "NOT reproduced: " in text


def test_latency_shift_reports_the_difference(tmp_path):
    root = T.golden_copy(tmp_path)
    T.scale_column(root / "rundirs" / "golden_rule", "decisions", "camera_to_command_ms", 1.1)
    [r] = [r for r in audit(load_claims(GOLDEN_CLAIMS), _views(root)) if r.claim.id == "rule-c2c-median"]
    assert r.computed == pytest.approx(22.0) and "differs by +2" in r.message


# --------------------------------------------------------------------------- claims semantics


def _one(claim: dict) -> dict:
    return {"claims_version": 1, "claims": [{"id": "c", **claim}]}


@pytest.fixture(scope="module")
def views():
    return _views(T.GOLDEN)


def test_tolerance_abs_and_rel(views):
    # golden_rule's hand_ms median is 30
    def ok(**kw):
        claim = {"metric": "hand_ms", "filter": {"run": "golden_rule"}, **kw}
        return evaluate(parse_claims(_one(claim)).claims[0], views).ok

    assert ok(value=30.0)
    assert not ok(value=30.5)
    assert ok(value=30.5, tolerance={"abs": 0.5})
    assert not ok(value=30.5, tolerance={"abs": 0.4})
    assert ok(value=33.0, tolerance={"rel": 0.1})  # 0.1 * 33 = 3.3 >= 3
    assert not ok(value=33.0, tolerance={"rel": 0.05})
    assert ok(at_least=29, at_most=31) and not ok(at_least=31) and not ok(at_most=29)


def test_uncomputable_figure_is_not_reproduced(views):
    c = parse_claims(_one({"metric": "svm_ms", "statistic": "median", "filter": {"run": "golden_rule"}, "value": 0.8}))
    r = evaluate(c.claims[0], views)
    assert not r.ok and r.computed is None and "undefined on no samples" in r.message


@pytest.mark.parametrize("claim,match", [
    ({"metric": "latency", "value": 1}, "unknown metric 'latency'"),
    ({"metric": "hand_ms", "statistic": "mode", "value": 1}, "unknown statistic 'mode'"),
    ({"metric": "hand_ms", "filter": {"colour": 1}, "value": 1}, "unknown filter 'colour'"),
    ({"metric": "hand_ms", "filter": {"where": {"speed": 1}}, "value": 1}, "unknown column 'speed'"),
    ({"metric": "hand_ms", "filter": {"mode": "DANCE"}, "value": 1}, "unknown name 'DANCE'"),
    ({"metric": "mode_share", "value": 1}, "needs parameter 'mode'"),
    ({"metric": "mode_share", "params": {"mode": "DANCE"}, "value": 1}, "unknown mode 'DANCE'"),
    ({"metric": "hand_ms", "params": {"x": 1}, "value": 1}, "unknown parameter 'x'"),
    ({"metric": "hand_ms"}, "needs a 'value'"),
    ({"metric": "hand_ms", "value": 1, "at_least": 0}, "not both"),
    ({"metric": "hand_ms", "at_least": 1, "tolerance": {"abs": 1}}, "applies to a 'value' claim only"),
    ({"metric": "hand_ms", "value": 1, "tolerance": {"pct": 1}}, "'abs' and/or 'rel'"),
    ({"metric": "hand_ms", "value": 1, "tolerance": {"abs": -1}}, "non-negative"),
    ({"metric": "hand_ms", "value": "fast"}, "must be a finite number"),
    ({"metric": "hand_ms", "value": 1, "code": "print(1)"}, "unknown key 'code'"),
])
def test_bad_claims_are_named(claim, match):
    with pytest.raises(ClaimsError, match=match) as e:
        parse_claims(_one(claim), path=Path("my.yaml"))
    assert "my.yaml: claim 1 ('c')" in str(e.value)


def test_bad_claims_files(tmp_path):
    with pytest.raises(ClaimsError, match="claims_version"):
        parse_claims({"claims_version": 2, "claims": [{"id": "a", "metric": "hand_ms", "value": 1}]})
    with pytest.raises(ClaimsError, match="reuses id 'a'"):
        parse_claims({"claims_version": 1, "claims": [{"id": "a", "metric": "hand_ms", "value": 1}] * 2})
    with pytest.raises(ClaimsError, match="non-empty list"):
        parse_claims({"claims_version": 1, "claims": []})
    p = tmp_path / "bad.yaml"
    p.write_text("claims: [unclosed\n")
    with pytest.raises(ClaimsError, match="bad.yaml: not valid YAML"):
        load_claims(p)
    with pytest.raises(ClaimsError, match="not found"):
        load_claims(tmp_path / "absent.yaml")


def test_claims_file_round_trip(tmp_path):
    p = tmp_path / "c.yaml"
    p.write_text(yaml.safe_dump(_one({"metric": "trial_passed", "statistic": "sum", "value": 4})))
    assert main_audit(p, [T.RULE, T.SVM], out=io.StringIO()) == 0


def test_audit_of_a_run_without_manifest_names_the_file(tmp_path):
    root = T.golden_copy(tmp_path)
    (root / "rundirs" / "golden_svm" / "manifest.json").unlink()
    with pytest.raises(RunLogError, match=r"golden_svm/manifest\.json: missing"):
        main_audit("golden", [root / "rundirs" / "golden_rule", root / "rundirs" / "golden_svm"], out=io.StringIO())


def test_audit_of_a_corrupt_row_names_file_and_row(tmp_path):
    root = T.golden_copy(tmp_path)
    T.set_cell(root / "rundirs" / "golden_rule", "decisions", 9, "cmd_ud", "sixty")
    with pytest.raises(RunLogError, match=r"decisions\.csv: row 10 \(line 11\), column 'cmd_ud': 'sixty' is not int"):
        main_audit("golden", [root / "rundirs" / "golden_rule"], out=io.StringIO())


def test_audit_of_a_truncated_table_warns_and_names_the_file(tmp_path):
    root = T.golden_copy(tmp_path)
    p = root / "rundirs" / "golden_rule" / "narrator.csv"
    p.write_bytes(p.read_bytes()[:-5])  # the last narrator row is cut off
    out = io.StringIO()
    assert main_audit("golden", [root / "rundirs" / "golden_rule", root / "rundirs" / "golden_svm"], out=out) == 1
    text = out.getvalue()
    assert "narrator.csv: dropped an incomplete last row" in text
    assert "FAIL pooled-narrator-calls" in text  # 4 calls left, 5 claimed
