"""igate report on the golden runs: Markdown + PNG, self-contained HTML, hand-computed figures."""

from __future__ import annotations

import base64
import importlib.util
import io
import re
from pathlib import Path

import pytest

from igate.analysis.metrics import RunView
from igate.analysis.report import ReportError, main_report, mode_segments, write_report
from igate.runlog import RunLogError, load_run

_spec = importlib.util.spec_from_file_location("_golden_tools", Path(__file__).parent / "golden" / "tools.py")
T = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(T)

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def md(tmp_path_factory):
    out = tmp_path_factory.mktemp("report")
    target = write_report([T.RULE, T.SVM], out=out, fps_window_s=1.0)
    return out, target.read_text(encoding="utf-8")


def _row(text: str, first_cell: str) -> list[str]:
    for line in text.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if cells and cells[0] == first_cell:
            return cells
    raise AssertionError(f"no table row starting with {first_cell!r}")


def test_markdown_latency_table_is_hand_computed(md):
    _, text = md
    # golden_rule comes first: c2c 10..30 ms, frame age 2..6 ms, RC wait 1..3 and jitter 0..3 ms
    assert _row(text, "camera_to_command_ms")[1:] == ["21", "20", "29", "20"]
    assert _row(text, "frame_age_ms")[1:4] == ["21", "4", "6"]
    assert _row(text, "transmit_wait_ms")[1:4] == ["60", "2", "3"]
    assert _row(text, "rc_jitter_ms")[1:4] == ["60", "1.5", "3"]
    # conditioned on execution: 11 Hands samples, 6 face samples, 7 rule samples
    assert _row(text, "hand_ms")[1:4] == ["11", "30", "39"]
    assert _row(text, "face_ms")[1:4] == ["6", "12.5", "14.75"]
    assert _row(text, "rule_ms")[1] == "7"


def test_markdown_cross_run_table_and_correlation(md):
    _, text = md
    assert _row(text, "golden_rule")[1:5] == ["21", "11.5", "2", "90"]
    assert _row(text, "golden_svm")[1:5] == ["12", "5.455", "0", "17"]
    # 413 / sqrt(37 * 4762) = 0.984 over 4 one-second windows
    assert "Pooled Pearson r of stream fps with battery: 0.984 over 4 window(s) of 1 s from 2 run(s)" in text


def test_markdown_trials_modes_search_narrator(md):
    _, text = md
    t4 = _row(text, "T4")
    assert t4[5] == "no" and "not airborne" in t4[6]
    assert _row(text, "T5")[8] == "no" and _row(text, "T1")[8] == "yes"
    assert "5 of 6 trials valid (1 excluded); 3 of 4 valid trials with an expected transition passed." in text
    assert "2 of 3 trials valid (1 excluded); 1 of 2 valid trials with an expected transition passed." in text
    assert "| 6.1 | 8.1 | 2 | SEARCH | 20 | nothing_seen: search: nothing seen |" in text
    assert "| 6.1 | 8.1 | 2 | 4 | 90 |" in text  # one episode, 4 yaw samples, 90 deg
    assert "| 5 | gguf:golden.gguf | 5 | 1 | 1 | 900 | 1100 |" in text
    # failsafe: 5 decisions, first at 22.7 s monotonic = 4.7 s after the svm run's first record
    # (t0 = 18 s: report times are relative to each run's first record), battery 15 %
    assert "| 17 | 14 | 14 | 4.3 | 5 | 4.7 | 15 | 0 |" in text
    assert "(t0 = 18.000 s on the monotonic clock of the CSV tables)" in text
    assert "1 duplicate frame row(s) removed" in text


def test_markdown_images_are_real_pngs(md):
    out, text = md
    names = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", text)
    assert len(names) == 11  # 5 per run + the fps-battery scatter
    for n in names:
        data = (out / n).read_bytes()
        assert data.startswith(PNG_MAGIC) and len(data) > 2000


def test_html_is_self_contained(tmp_path):
    out = io.StringIO()
    assert main_report([T.RULE], html=True, out=tmp_path, stream=out) == 0
    html = (tmp_path / "report.html").read_text(encoding="utf-8")
    assert "report written to" in out.getvalue()
    srcs = re.findall(r"src='([^']+)'", html)
    assert len(srcs) == 5 and all(s.startswith("data:image/png;base64,") for s in srcs)
    assert base64.b64decode(srcs[0].split(",", 1)[1]).startswith(PNG_MAGIC)
    assert not re.search(r"(href|src)=['\"]https?:", html)
    assert "<td>camera_to_command_ms</td><td>21</td><td>20</td><td>29</td>" in html
    assert list(tmp_path.iterdir()) == [tmp_path / "report.html"]


def test_mode_segments_by_hand():
    segs = mode_segments(RunView(load_run(T.SVM)))
    assert [(s["mode"], s["decisions"]) for s in segs] == [
        ("HOVER", 3), ("GESTURE", 7), ("HOVER", 2), ("SEARCH", 4), ("BATTERY_FAILSAFE", 5),
    ]
    assert segs[1]["start"] == pytest.approx(20.636)  # k = 3: 20.6 s + 36 ms


def test_default_output_directory_for_one_run(tmp_path):
    root = T.golden_copy(tmp_path)
    target = write_report([root / "rundirs" / "golden_svm"])
    assert target == root / "rundirs" / "golden_svm" / "report" / "report.md"


def test_report_errors(tmp_path):
    with pytest.raises(ReportError, match="at least one run"):
        write_report([])
    root = T.golden_copy(tmp_path)
    (root / "rundirs" / "golden_rule" / "manifest.json").unlink()
    with pytest.raises(RunLogError, match=r"manifest\.json: missing"):
        write_report([root / "rundirs" / "golden_rule"], out=tmp_path / "r")
    T.set_cell(root / "rundirs" / "golden_svm", "telemetry", 3, "battery_pct", "full")
    with pytest.raises(RunLogError, match=r"telemetry\.csv: row 4 \(line 5\), column 'battery_pct'"):
        write_report([root / "rundirs" / "golden_svm"], out=tmp_path / "r")
    with pytest.raises(RunLogError, match="not a run directory"):
        write_report([tmp_path / "nowhere"], out=tmp_path / "r")


def test_report_of_a_crashed_run_says_so(tmp_path):
    root = T.golden_copy(tmp_path)
    run = root / "rundirs" / "golden_rule"
    (run / "summary.json").unlink()
    p = run / "telemetry.csv"
    p.write_bytes(p.read_bytes()[:-3])
    text = write_report([run], out=tmp_path / "r").read_text()
    assert "telemetry.csv: dropped an incomplete last row" in text
    assert "summary.json missing" in text
