"""``igate report RUN... [--html] [--out DIR]``: every figure of a run, from its logs.

Per run: latency (camera-to-command, frame age, transmit wait, RC jitter; median
and p95; stage costs conditioned on execution), stream rate and reconnects, the
mode timeline with entry reasons, similarity and authorization, RC setpoints,
search coverage per SEARCH episode, battery and failsafe, narrator, trials
(validity, exclusion, expected transition), and events.  With several runs, a
cross-run table (fps, reconnects, battery, airborne time) and the pooled Pearson r
of windowed fps with battery.  Every number goes through
:mod:`igate.analysis.metrics`, so the report and ``igate audit`` agree by
construction.

Output: ``report.md`` plus ``*.png`` in the output directory, or one
self-contained ``report.html`` (PNG embedded as base64) with ``html=True``.  The
default output directory is ``RUN/report`` for one run and ``./report`` for several.
"""

from __future__ import annotations

import base64
import html as _html
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Sequence, TextIO

from igate.analysis import plots
from igate.analysis.metrics import (
    DEFAULT_FPS_WINDOW_S, Filter, MetricError, RunView, figure, fps_battery_points, pearson_r,
)
from igate.errors import UserError
from igate.runlog import load_run


class ReportError(UserError):
    """A report that cannot be written (bad output directory, no runs)."""


# --------------------------------------------------------------------------- document model


@dataclass
class Heading:
    level: int
    text: str


@dataclass
class Para:
    text: str


@dataclass
class Table:
    header: list[str]
    rows: list[list[str]]


@dataclass
class Image:
    name: str  # file name for Markdown output
    png: bytes
    caption: str


@dataclass
class Document:
    title: str
    blocks: list[Any] = field(default_factory=list)

    def h(self, level: int, text: str) -> None:
        self.blocks.append(Heading(level, text))

    def p(self, text: str) -> None:
        self.blocks.append(Para(text))

    def table(self, header: list[str], rows: list[list[Any]]) -> None:
        self.blocks.append(Table(header, [[_s(c) for c in r] for r in rows]))

    def image(self, name: str, png: bytes | None, caption: str) -> None:
        if png:
            self.blocks.append(Image(name, png, caption))


def _s(v: Any) -> str:
    if v is None:
        return "—"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        return f"{v:.4g}" if abs(v) < 1e5 else f"{v:.0f}"
    return str(v)


def to_markdown(doc: Document) -> tuple[str, dict[str, bytes]]:
    lines = [f"# {doc.title}", ""]
    files: dict[str, bytes] = {}
    for b in doc.blocks:
        if isinstance(b, Heading):
            lines += ["#" * (b.level + 1) + " " + b.text, ""]
        elif isinstance(b, Para):
            lines += [b.text, ""]
        elif isinstance(b, Table):
            esc = [[c.replace("|", "\\|") for c in r] for r in [b.header] + b.rows]
            lines.append("| " + " | ".join(esc[0]) + " |")
            lines.append("|" + "---|" * len(b.header))
            lines += ["| " + " | ".join(r) + " |" for r in esc[1:]]
            lines.append("")
        elif isinstance(b, Image):
            files[b.name] = b.png
            lines += [f"![{b.caption}]({b.name})", ""]
    return "\n".join(lines), files


def to_html(doc: Document) -> str:
    e = _html.escape
    out = [
        "<!DOCTYPE html><html><head><meta charset='utf-8'>",
        f"<title>{e(doc.title)}</title>",
        "<style>body{font-family:sans-serif;max-width:60em;margin:auto}"
        "table{border-collapse:collapse;margin:0.5em 0}td,th{border:1px solid #ccc;padding:2px 6px;"
        "text-align:right}th{background:#eee}img{max-width:100%}</style></head><body>",
        f"<h1>{e(doc.title)}</h1>",
    ]
    for b in doc.blocks:
        if isinstance(b, Heading):
            out.append(f"<h{b.level + 1}>{e(b.text)}</h{b.level + 1}>")
        elif isinstance(b, Para):
            out.append(f"<p>{e(b.text)}</p>")
        elif isinstance(b, Table):
            out.append("<table><tr>" + "".join(f"<th>{e(h)}</th>" for h in b.header) + "</tr>")
            out += ["<tr>" + "".join(f"<td>{e(c)}</td>" for c in r) + "</tr>" for r in b.rows]
            out.append("</table>")
        elif isinstance(b, Image):
            data = base64.b64encode(b.png).decode("ascii")
            out.append(f"<figure><img alt='{e(b.caption)}' src='data:image/png;base64,{data}'>"
                       f"<figcaption>{e(b.caption)}</figcaption></figure>")
    out.append("</body></html>")
    return "\n".join(out)


# --------------------------------------------------------------------------- sections


def _fig(views: Sequence[RunView], metric: str, stat: str | None = None, flt: Filter | None = None,
         params: dict[str, Any] | None = None) -> float | None:
    try:
        return figure(metric, views, stat, flt, params)[0]
    except MetricError:
        return None


def _n(views: Sequence[RunView], metric: str, flt: Filter | None = None) -> int:
    try:
        return figure(metric, views, "count", flt)[0].__int__()
    except MetricError:
        return 0


def _latency(doc: Document, v: RunView) -> None:
    doc.h(2, "Latency")
    doc.p("Medians and 95th percentiles over the samples each stage produced; a throttled stage "
          "contributes only where it ran (n = frames where it executed).")
    rows = []
    for m in ("camera_to_command_ms", "frame_age_ms", "transmit_wait_ms", "rc_jitter_ms", "decode_ms",
              "hand_ms", "face_ms", "rule_ms", "svm_ms", "embed_ms", "detection_age_ms"):
        n = _n([v], m)
        if n == 0 and m in ("rule_ms", "svm_ms"):
            continue
        rows.append([m, n, _fig([v], m, "median"), _fig([v], m, "p95"), _fig([v], m, "mean")])
    doc.table(["figure", "n", "median", "p95", "mean"], rows)
    doc.image(f"{v.name}-latency.png", plots.latency(v), "latency distributions")


def _stream(doc: Document, v: RunView) -> None:
    doc.h(2, "Stream")
    events = [e for e in v.rows("events") if e.get("kind") == "video_reconnect"]
    doc.table(["frames consumed (dedup)", "duplicate rows", "dropped in buffer", "stream fps", "consumed fps",
               "video reconnects"],
              [[len(v.frames), v.duplicate_frames, sum(int(f.get("dropped_before") or 0) for f in v.frames),
                _fig([v], "stream_fps", "value"), _fig([v], "consumed_fps", "value"), len(events)]])
    if events:
        doc.table(["t (s)", "reconnect"], [[_rel(v, e.get("t")), e.get("detail")] for e in events])


def _rel(v: RunView, t: Any) -> Any:
    """A run timestamp as seconds since the run's first record (the plots' origin too)."""
    return None if t is None else float(t) - plots.run_t0(v)


def mode_segments(v: RunView) -> list[dict[str, Any]]:
    segs: list[dict[str, Any]] = []
    for d in v.decisions:
        if segs and segs[-1]["mode"] == d.get("mode"):
            segs[-1]["end"] = d["t"]
            segs[-1]["decisions"] += 1
            continue
        if segs:
            segs[-1]["end"] = d["t"]
        segs.append({"mode": d.get("mode"), "start": d["t"], "end": d["t"], "decisions": 1,
                     "reason": d.get("reason"), "reason_text": d.get("reason_text")})
    return segs


def _modes(doc: Document, v: RunView) -> None:
    doc.h(2, "Mode timeline")
    segs = mode_segments(v)
    doc.table(["start (s)", "end (s)", "duration (s)", "mode", "decisions", "entry reason"],
              [[_rel(v, s["start"]), _rel(v, s["end"]), s["end"] - s["start"], s["mode"], s["decisions"],
                f"{s['reason']}: {s['reason_text']}" if s["reason_text"] else s["reason"]] for s in segs])
    doc.image(f"{v.name}-modes.png", plots.mode_timeline(v), "mode over time")


def _identity(doc: Document, v: RunView) -> None:
    doc.h(2, "Identity and RC")
    emb = v.cfg("identity", "embedder", None)
    sub = v.cfg("identity", emb, {}) if emb else {}
    tau_on = sub.get("tau_on") if isinstance(sub, dict) else None
    tau_off = sub.get("tau_off") if isinstance(sub, dict) else None
    doc.table(["authorized share", "scored frames", "similarity median", "similarity min",
               "non-zero GESTURE commands while unauthorized"],
              [[_fig([v], "authorized_share"), _n([v], "similarity"), _fig([v], "similarity", "median"),
                _fig([v], "similarity", "min"), _fig([v], "nonzero_gesture_commands_while_unauthorized")]])
    doc.image(f"{v.name}-identity.png", plots.identity(v, tau_on=tau_on, tau_off=tau_off),
              f"similarity and authorization (tau_on {tau_on}, tau_off {tau_off})")
    doc.image(f"{v.name}-rc.png", plots.rc(v), "RC setpoints over time")


def _search(doc: Document, v: RunView) -> None:
    doc.h(2, "Search coverage")
    if not v.episodes:
        doc.p("No SEARCH episode.")
        return
    doc.table(["start (s)", "end (s)", "duration (s)", "yaw samples", "coverage (deg)"],
              [[_rel(v, e.start), _rel(v, e.end), e.end - e.start, e.n_yaw_samples, e.coverage_deg] for e in v.episodes])
    doc.p(f"Median coverage {_s(_fig([v], 'search_yaw_coverage_deg', 'median'))} deg over "
          f"{len(v.episodes)} episode(s) (unwrapped signed yaw telemetry).")


def _battery(doc: Document, v: RunView) -> None:
    doc.h(2, "Battery and failsafe")
    bats = [t["battery_pct"] for t in v.telemetry if t.get("battery_pct") is not None]
    fs = [d for d in v.decisions if d.get("mode") == "BATTERY_FAILSAFE"]
    doc.table(["battery start", "battery end", "battery min", "airborne (s)", "failsafe decisions",
               "first failsafe t (s)", "battery at first failsafe", "takeoffs after failsafe"],
              [[bats[0] if bats else None, bats[-1] if bats else None, min(bats) if bats else None,
                _fig([v], "airborne_s", "value"), len(fs), _rel(v, fs[0]["t"]) if fs else None,
                fs[0].get("battery_pct") if fs else None, _fig([v], "takeoffs_after_failsafe", "count")]])
    doc.image(f"{v.name}-battery.png", plots.battery(v, failsafe_times=[fs[0]["t"]] if fs else []),
              "battery and height")


def _narrator(doc: Document, v: RunView) -> None:
    doc.h(2, "Narrator")
    rows = v.rows("narrator")
    if not rows:
        doc.p("No narrator rows.")
        return
    backends = sorted({str(r.get("backend")) for r in rows})
    doc.table(["rows", "backends", "model calls", "timeouts", "guard rejections", "latency median (ms)",
               "latency mean (ms)", "latency p95 (ms)"],
              [[len(rows), ", ".join(backends), _fig([v], "narrator_calls"), _fig([v], "narrator_timeouts"),
                _fig([v], "narrator_guard_rejections"), _fig([v], "narrator_latency_ms", "median"),
                _fig([v], "narrator_latency_ms", "mean"), _fig([v], "narrator_latency_ms", "p95")]])


def _trials(doc: Document, v: RunView) -> None:
    doc.h(2, "Trials")
    if not v.trials:
        doc.p("No trials.")
        return
    doc.table(["trial", "kind", "cue", "t_start", "t_end", "valid", "exclusion", "expected", "passed",
               "transition at (s)"],
              [[o.trial_id, o.kind, o.cue, _rel(v, o.t_start), _rel(v, o.t_end), o.valid, o.exclusion or "",
                o.expected_transition, o.passed, _rel(v, o.transition_t)] for o in v.trials])
    valid = [o for o in v.trials if o.valid]
    judged = [o for o in valid if o.passed is not None]
    doc.p(f"{len(valid)} of {len(v.trials)} trials valid ({len(v.trials) - len(valid)} excluded); "
          f"{sum(1 for o in judged if o.passed)} of {len(judged)} valid trials with an expected transition passed.")


def _events(doc: Document, v: RunView) -> None:
    rows = v.rows("events")
    if rows:
        doc.h(2, "Events")
        doc.table(["t (s)", "kind", "detail"], [[e.get("t"), e.get("kind"), e.get("detail")] for e in rows])


def _run_header(doc: Document, v: RunView) -> None:
    m = v.run.manifest
    clf, emb = m.get("classifier") or {}, m.get("embedder") or {}
    git = m.get("git") or {}
    doc.h(1, f"Run {v.name}")
    doc.table(["path", "created (UTC)", "git", "classifier", "embedder", "hands/faces every n"],
              [[str(v.run.path), m.get("created_utc"), f"{git.get('commit')}{' (dirty)' if git.get('dirty') else ''}",
                f"{clf.get('name')} {clf.get('feature_variant') or ''}".strip(),
                f"{emb.get('name')} ({emb.get('crop')})",
                f"{v.cfg('perception', 'hands_every_n', None)}/{v.cfg('perception', 'faces_every_n', None)}"]])
    scale = (m.get("fly") or {}).get("time_scale", 1.0)
    doc.p(f"Times below are seconds since the run's first record (t0 = {plots.run_t0(v):.3f} s on the "
          "monotonic clock of the CSV tables)"
          + (f"; the run used a time scale of {scale:g} (`igate demo --speed`), so they are scenario seconds."
             if scale not in (None, 1.0) else "."))
    for w in v.run.warnings:
        doc.p(f"Warning: {w}")
    if v.duplicate_frames:
        doc.p(f"{v.duplicate_frames} duplicate frame row(s) removed (same seq) before any figure.")


SECTIONS: tuple[Callable[[Document, RunView], None], ...] = (
    _run_header, _latency, _stream, _modes, _identity, _search, _battery, _narrator, _trials, _events,
)


def _cross_run(doc: Document, views: Sequence[RunView], fps_window_s: float) -> None:
    doc.h(1, "Across runs")
    rows = []
    for v in views:
        bats = [t["battery_pct"] for t in v.telemetry if t.get("battery_pct") is not None]
        rows.append([v.name, len(v.frames), _fig([v], "stream_fps", "value"), _fig([v], "video_reconnects", "sum"),
                     bats[0] if bats else None, bats[-1] if bats else None, _fig([v], "airborne_s", "value"),
                     _fig([v], "trial_valid", "sum"), _fig([v], "trial_passed", "sum")])
    doc.table(["run", "frames", "stream fps", "reconnects", "battery start", "battery end", "airborne (s)",
               "valid trials", "passed trials"], rows)
    pts = [(v.name, f, b) for v in views for f, b in fps_battery_points(v, v.frames, fps_window_s)]
    try:
        r = pearson_r([p[1] for p in pts], [p[2] for p in pts])
        doc.p(f"Pooled Pearson r of stream fps with battery: {r:.3f} over {len(pts)} window(s) of "
              f"{fps_window_s:g} s from {len(views)} run(s).")
    except MetricError as e:
        doc.p(f"Pooled fps–battery correlation not computable: {e} ({len(pts)} window(s) of {fps_window_s:g} s).")
    doc.image("fps-battery.png", plots.fps_vs_battery(pts), "stream fps against battery, one point per window")


def build_document(views: Sequence[RunView], *, fps_window_s: float = DEFAULT_FPS_WINDOW_S) -> Document:
    title = f"IGate report: {views[0].name}" if len(views) == 1 else f"IGate report: {len(views)} runs"
    doc = Document(title)
    if len(views) > 1:
        _cross_run(doc, views, fps_window_s)
    for v in views:
        for section in SECTIONS:
            section(doc, v)
    return doc


def write_report(runs: Sequence[str | Path], *, html: bool = False, out: str | Path | None = None,
                 fps_window_s: float = DEFAULT_FPS_WINDOW_S) -> Path:
    """Write the report; returns the path of report.md or report.html."""
    if not runs:
        raise ReportError("igate report needs at least one run directory")
    if not fps_window_s > 0:
        raise ReportError(f"fps window {fps_window_s!r} s: expected a positive number of seconds")
    views = [RunView(load_run(r)) for r in runs]
    out_dir = Path(out) if out is not None else (Path(runs[0]) / "report" if len(runs) == 1 else Path("report"))
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise ReportError(f"cannot create report directory {str(out_dir)!r}: {e.strerror}") from None
    doc = build_document(views, fps_window_s=fps_window_s)
    try:
        if html:
            target = out_dir / "report.html"
            target.write_text(to_html(doc), encoding="utf-8")
        else:
            text, files = to_markdown(doc)
            for name, data in files.items():
                (out_dir / name).write_bytes(data)
            target = out_dir / "report.md"
            target.write_text(text, encoding="utf-8")
    except OSError as e:
        raise ReportError(f"cannot write the report in {str(out_dir)!r}: {e.strerror}") from None
    return target


def main_report(runs: Sequence[str | Path], *, html: bool = False, out: str | Path | None = None,
                fps_window_s: float = DEFAULT_FPS_WINDOW_S, stream: TextIO | None = None) -> int:
    target = write_report(runs, html=html, out=out, fps_window_s=fps_window_s)
    print(f"report written to {target}", file=stream if stream is not None else sys.stdout)
    return 0
