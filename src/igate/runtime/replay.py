"""``igate replay RUN --set key=value...``: perception -> gate -> arbiter again, on the recorded frames.

The paper's paired ablations (crop freshness Delta_max on/off, hysteresis on/off) are
redone on identical data: the frames of a run flown with ``--record-video``, under
changed parameters, with the **logged times as the clock** (a ManualClock set to each
row's time).  The output is a new run directory whose manifest records
``replay_of`` (the source run) and ``replay`` (the overrides, the keys that changed
and how identity was reproduced).

What is replayed, in the recorded order of the ``decisions`` table:

- a ``frame`` decision: the frame with that seq (decoded again from ``video.h264``, or
  read again from the referenced video file) at ``t_consume`` — perception, the
  gesture classifier, the identity step, the arbiter; its setpoint time is the
  logged ``t``;
- a ``tick`` decision: the 10 Hz arbiter tick at the logged ``t``.

Inputs that came from outside the process are taken from the log: the telemetry a
decision used (``battery_pct``, ``telemetry_t_rx``, ``airborne``) and the arming
time (the ``session_start`` event).  The narrator and the RC sender do not run
(they do not feed back into decisions); SDK commands, telemetry and trials are
copied so airborne intervals, search coverage and trial figures still compute.

Identity — the embedder ran asynchronously in its own process, so *which* score
reached the gate on *which* step depended on timing.  Two modes:

``recorded`` (the default whenever no parameter that changes embeddings changed):
    every ``embeds`` row (step index, detection seq/t_rx/box centre, score) is
    applied on the same identity step as live, through the new gate.  Gate
    parameters (``identity.max_crop_age_s``, ``identity.k``, the embedder's
    ``tau_on``/``tau_off``, ``identity.gate_absence_close_s``) and everything in
    ``control.*``/``gesture.*`` take effect.  Unchanged parameters reproduce the
    recorded decisions exactly (tests/analysis/test_replay.py).  Limitation: a
    changed ``max_crop_age_s`` re-judges the recorded scores at the gate; crops the
    live worker refused as stale at submission are not re-created (use
    ``--reembed`` to re-embed every detection).
``reembedded`` (forced by a change to any key in :data:`REEMBED_KEYS` or a
    ``perception.*`` key, or by ``--reembed``): the operator is re-enrolled from the
    recording (the frames before arming, or the file the live run enrolled from)
    and every detection is embedded synchronously on its own frame (the clock stands
    still meanwhile), as a deterministic file run does.  Timing-dependent effects of
    the live embedder (queueing, late scores) are then absent by construction.
"""

from __future__ import annotations

import json
import logging
import math
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterator, Mapping, Sequence

import numpy as np

from igate.clock import ManualClock
from igate.config import Config, load_config
from igate.errors import UserError

log = logging.getLogger(__name__)

#: Identity keys whose change changes the embeddings (or the template) themselves.
REEMBED_KEYS = (
    "identity.embedder", "identity.crop", "identity.padded_crop_margin", "identity.enrol_n",
    "identity.enrol_min_face_px", "identity.enrol_min_score", "identity.enrol_min_sharpness",
    "identity.max_faces_embedded", "identity.arcface_onnx.model_path", "identity.arcface_onnx.model_sha256",
    "identity.dlib.backend",
)
#: Decision columns that must agree for "reproduces the recorded decisions exactly".
DECISION_KEYS = (
    "t", "source", "seq", "t_rx", "mode", "prev_mode", "candidate_mode", "reason", "reason_text",
    "cmd_lr", "cmd_fb", "cmd_ud", "cmd_yaw", "authorized", "gesture", "battery_pct",
    "failsafe_threshold_pct", "telemetry_t_rx", "airborne",
)


class ReplayError(UserError):
    """A run that cannot be replayed (not recorded, inconsistent, or a bad override)."""


# ---------------------------------------------------------------------------- config diff


def _flatten(d: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in d.items():
        if isinstance(v, Mapping):
            out.update(_flatten(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


def changed_keys(old: Mapping[str, Any], new: Mapping[str, Any]) -> dict[str, tuple[Any, Any]]:
    a, b = _flatten(old), _flatten(new)
    return {k: (a.get(k), b.get(k)) for k in sorted(set(a) | set(b)) if a.get(k) != b.get(k)}


def needs_reembed(changed: Mapping[str, Any]) -> list[str]:
    """The changed keys that invalidate the recorded scores."""
    return [k for k in changed if k in REEMBED_KEYS or k.startswith("perception.")]


# ---------------------------------------------------------------------------- frames


def _source_frames(run: Any, recording: Mapping[str, Any]) -> Iterator[tuple[int, np.ndarray]]:
    kind = recording.get("kind")
    if kind == "file":
        from igate.camera.file import iter_video_frames
        from igate.runlog.manifest import sha256_file

        p = Path(str(recording.get("path")))
        if not p.is_file():
            raise ReplayError(f"{run.path}: the recorded video file {str(p)!r} is gone")
        if sha256_file(p) != recording.get("sha256"):
            raise ReplayError(f"{run.path}: the video file {str(p)!r} changed since the run "
                              f"(SHA-256 differs from the manifest's {recording.get('sha256')})")
        for i, (_t, img) in enumerate(iter_video_frames(p)):
            yield i + 1, img
    elif kind == "drone":
        from igate.runtime.recorder import iter_recorded_frames

        yield from iter_recorded_frames(run.path, run.tables["video_index"])
    else:
        raise ReplayError(f"{run.path}: manifest recording kind {kind!r}; expected 'file' or 'drone'")


class _FrameCursor:
    """Walks the recorded frames forward to the seq asked for (frames are consumed in seq order)."""

    def __init__(self, it: Iterator[tuple[int, np.ndarray]], where: str) -> None:
        self._it = it
        self._where = where
        self._last: tuple[int, np.ndarray] | None = None

    def get(self, seq: int) -> np.ndarray:
        while self._last is None or self._last[0] < seq:
            try:
                self._last = next(self._it)
            except StopIteration:
                raise ReplayError(f"{self._where}: the recording ends before frame seq {seq}") from None
        if self._last[0] != seq:
            raise ReplayError(f"{self._where}: frame seq {seq} is not in the recording")
        return self._last[1]


# ---------------------------------------------------------------------------- the replay


@dataclass
class ReplayResult:
    path: Path
    identity_mode: str
    changed: dict[str, tuple[Any, Any]]
    decisions: int
    frames: int


def _enrol_frames(run: Any, recording: Mapping[str, Any], t_start: float) -> Iterator[Any]:
    """Frames the live run could enrol from: before arming (drone), or the enrolment file."""
    from igate.frames import Frame

    if recording.get("kind") == "file":
        from igate.camera.file import iter_video_frames

        fly = run.manifest.get("fly") or {}
        src = fly.get("enrol_from") or recording.get("path")
        for i, (t, img) in enumerate(iter_video_frames(src)):
            yield Frame(i + 1, img, float(t), float(t), 0.0)
        return
    t_rx = {}
    for r in run.tables["video_index"]:
        for s in str(r.get("seqs") or "").split():
            t_rx[int(s)] = float(r["t_rx"])
    for seq, img in _source_frames(run, recording):
        if t_rx.get(seq, math.inf) >= t_start:
            return
        yield Frame(seq, img, t_rx[seq], t_rx[seq], 0.0)


def replay_run(run_dir: str | Path, overrides: Sequence[str] = (), *, runs_dir: str | Path | None = None,
               reembed: bool = False, command_line: Sequence[str] | None = None,
               progress: Callable[[str], None] | None = None) -> ReplayResult:
    """Replay ``run_dir`` under ``overrides`` into a new run directory (see the module doc)."""
    from igate.frames import Frame, FrameRead
    from igate.identity.gate import SchmittGate
    from igate.identity.live import IdentityStepper, RecordedIdentityStep
    from igate.runlog import load_run
    from igate.runlog.manifest import build_manifest
    from igate.runlog.writer import RunWriter
    from igate.runtime.fly import build_classifier, build_perception
    from igate.runtime.session import session_start_event
    from igate.runtime.step import FlightStep, StepRecords, Telemetry

    say = progress or (lambda msg: log.info(msg))
    src = load_run(run_dir)
    man = src.manifest
    recording = man.get("recording")
    if not isinstance(recording, Mapping) or not (man.get("biometric_data") or {}).get("raw_video"):
        raise ReplayError(f"{src.path}: not recorded (fly it with --record-video to replay it)")
    base = man.get("config")
    if not isinstance(base, Mapping):
        raise ReplayError(f"{src.path}/manifest.json: no config section to replay under")
    base = {k: v for k, v in base.items()}
    cfg: Config = load_config(base=base, overrides=list(overrides))
    if runs_dir is not None:
        cfg = load_config(base=cfg.to_dict(), overrides=[f"run.runs_dir={str(runs_dir)!r}"])
    changed = {k: v for k, v in changed_keys(base, cfg.to_dict()).items() if k != "run.runs_dir"}
    why_reembed = needs_reembed(changed)
    mode = "reembedded" if (reembed or why_reembed) else "recorded"

    starts = [e for e in src.tables["events"] if e.get("kind") == "session_start"]
    if not starts:
        raise ReplayError(f"{src.path}/events.csv: no session_start event (a run from an older IGate?)")
    t_start = float(starts[0]["t"])
    expect_telemetry = "expect_telemetry=1" in str(starts[0].get("detail") or "")
    frames_by_seq: dict[int, Mapping[str, Any]] = {}
    for r in src.tables["frames"]:
        frames_by_seq.setdefault(int(r["seq"]), r)
    decisions = src.tables["decisions"]

    clf_info = man.get("classifier") or {}
    name = str(clf_info.get("name") or cfg.gesture.classifier)
    classifier, clf_info2 = build_classifier(cfg, name=name, model_path=clf_info.get("model_path"),
                                             model_sha256=clf_info.get("model_sha256"))

    out = RunWriter.create(cfg.run.runs_dir)
    failed = False
    worker = None
    perception = None
    step = None
    try:
        out.write_manifest(build_manifest(
            config=cfg.to_dict(), command_line=list(command_line if command_line is not None else sys.argv),
            seeds={"run": cfg.run.seed, "split": cfg.gesture.split_seed}, classifier=clf_info2,
            embedder=man.get("embedder") or {}, prereg_sha256=man.get("prereg_sha256"),
            biometric_video=False,
            extra={"replay_of": {"run": str(src.path.resolve()), "name": src.path.name,
                                 "created_utc": man.get("created_utc")},
                   "replay": {"overrides": list(overrides), "identity": mode,
                              "reembed_because": why_reembed,
                              "changed": {k: [a, b] for k, (a, b) in changed.items()}},
                   "fly": man.get("fly"), "recording": None},
        ))
        say(f"replay of {src.path.name} -> {out.path} (identity: {mode})")
        # Copied: what came from outside the process and what trials/airborne figures need.
        for row in src.tables["telemetry"]:
            out.write("telemetry", row)
        for row in src.tables["trials"]:
            out.write("trials", row)
        for row in src.tables["commands"]:
            if row.get("channel") == "sdk":
                out.write("commands", row)

        clock = ManualClock(start_s=t_start)
        gate = SchmittGate.from_config(cfg.identity)
        identity: IdentityStepper
        if mode == "recorded":
            identity = RecordedIdentityStep(src.tables["embeds"], gate)
        else:
            identity, worker = _reembed_identity(cfg, src, recording, t_start, clock, gate, say)
        perception = build_perception(cfg)
        # The same step igate fly drives; the recorded telemetry and setpoint times go in
        # as its arguments (the RC sender and the narrator do not feed back into decisions).
        # A run recorded before command provenance existed (schema < 3, issue 16) decided by
        # presence (a_t alone): its replay keeps that rule so its decisions reproduce; every
        # newer run replays through tracks, per-track identity and binding, as it flew.
        recorded_schema = int(man.get("schema_version") or 1)
        provenance = "track" if recorded_schema >= 3 else "presence"
        step = FlightStep(cfg, clock=clock, perception=perception, classifier=classifier, classifier_name=name,
                          identity=identity, t_start=t_start, expect_telemetry=expect_telemetry,
                          provenance=provenance)
        out.write("events", session_start_event(t_start, expect_telemetry))
        mode_counts: dict[str, int] = {}

        def write(recs: StepRecords) -> None:
            for e in recs.embeds:
                out.write("embeds", e.to_record())
            out.write("decisions", recs.decision_record.to_record())
            if recs.frame_record is not None:
                out.write("frames", recs.frame_record.to_record())
            m = str(recs.decision.mode)
            mode_counts[m] = mode_counts.get(m, 0) + 1

        cursor = _FrameCursor(_source_frames(src, recording), str(src.path))
        n_frames = 0
        for k, d in enumerate(decisions):
            telemetry = Telemetry(battery_pct=d.get("battery_pct"), t_rx=d.get("telemetry_t_rx"),
                                  airborne=bool(d.get("airborne")))
            if d.get("source") == "frame":
                seq = int(d["seq"])
                fr = frames_by_seq.get(seq)
                if fr is None:
                    raise ReplayError(f"{src.path}/decisions.csv row {k + 1}: frame seq {seq} has no frames row")
                t_consume = float(fr["t_consume"])
                _set(clock, t_consume)
                img = cursor.get(seq)
                frame = Frame(seq, img, float(fr["t_rx"]), float(fr["t_rx"]), float(fr.get("decode_ms") or 0.0))
                write(step.on_frame(FrameRead(frame, t_consume - frame.t_rx, t_consume), telemetry,
                                    t_setpoint=float(d["t"])))
                n_frames += 1
            else:
                t = float(d["t"])
                _set(clock, t)
                write(step.on_tick(t, telemetry))
            _set(clock, float(d["t"]))
        out.write("events", {"t": clock.now(), "kind": "replay_done",
                             "detail": f"{len(decisions)} decisions, {n_frames} frames, identity {mode}"})
        out.write_summary({"t_end": clock.now(), "frames": n_frames, "decisions": len(decisions),
                           "replay_of": src.path.name, "identity": mode,
                           "mode_counts": mode_counts})
        return ReplayResult(out.path, mode, changed, len(decisions), n_frames)
    except BaseException:
        # a failed replay leaves no half-written run directory behind (it is derived data:
        # rerunning the command recreates it)
        failed = True
        raise
    finally:
        for obj in (perception, worker, step):
            if obj is not None:
                try:
                    obj.close()
                except Exception as e:
                    log.warning("replay shutdown: %s", e)
        out.close()
        if failed:
            import shutil

            shutil.rmtree(out.path, ignore_errors=True)


def _set(clock: ManualClock, t: float) -> None:
    if t > clock.now():
        clock.set(t)


def _reembed_identity(cfg: Config, src: Any, recording: Mapping[str, Any], t_start: float, clock: ManualClock,
                      gate: Any, say: Callable[[str], None]):
    from igate.identity.embedder import EmbedderSpec
    from igate.identity.enrol import enrol_from_config
    from igate.identity.worker import EmbedderWorker
    from igate.perception.faces import FaceDetector
    from igate.identity.live import IdentityStep

    say("re-enrolling the operator from the recording and re-embedding synchronously")
    detector = FaceDetector.from_config(cfg.perception)
    try:
        template = enrol_from_config(_enrol_frames(src, recording, t_start), detector,
                                     EmbedderSpec.from_config(cfg.identity).build(), cfg.identity, clock=ManualClock(0.0))
    except UserError as e:
        raise ReplayError(f"re-embedding needs a re-enrolment from the recording, which failed: {e}") from None
    finally:
        detector.close()
    worker = EmbedderWorker.from_config(cfg.identity, clock=clock, size_jobs=False)  # sync: deterministic job sizes
    worker.start(wait=True)
    return IdentityStep(worker, template, gate, clock=clock, sync=True), worker


# ---------------------------------------------------------------------------- comparison and figures


def compare_decisions(a: Sequence[Mapping[str, Any]], b: Sequence[Mapping[str, Any]],
                      *, keys: Sequence[str] = DECISION_KEYS, limit: int = 10) -> list[str]:
    """Differences between two decisions tables (empty: identical on ``keys``)."""
    diffs: list[str] = []
    if len(a) != len(b):
        diffs.append(f"row count {len(a)} != {len(b)}")
    for i, (x, y) in enumerate(zip(a, b)):
        bad = [k for k in keys if x.get(k) != y.get(k)]
        if bad:
            diffs.append(f"row {i + 1}: " + ", ".join(f"{k} {x.get(k)!r} != {y.get(k)!r}" for k in bad))
            if len(diffs) >= limit:
                break
    return diffs


def ablation_figures(run_dir: str | Path) -> dict[str, float | int | None]:
    """The paired-ablation figures of one run (paper §V-F), from its tables.

    - ``background_share``: of frames with a score applied, the share whose S_t is
      below the run's ``tau_off`` (outside the operator's population; the paper's
      "scoring in the background population");
    - ``authorized_share``: a_t over all consumed frames;
    - ``search_decisions``: decisions in SEARCH; ``search_entries``: decisions that
      entered SEARCH (the sweeps started);
    - ``mode_switches_per_min``: decisions with mode != prev_mode per minute of the
      decision time span;
    - ``impostor_authorized_share``: a_t over frames (by ``t_rx``) inside trials whose
      cue is ``impostor`` (None without such trials).
    """
    from igate.runlog import load_run

    run = load_run(run_dir)
    ident = (run.manifest.get("config") or {}).get("identity") or {}
    emb = ident.get("embedder", "dlib")
    tau_off = float((ident.get(emb) or {}).get("tau_off", 0.0))
    frames = list({r["seq"]: r for r in reversed(run.tables["frames"])}.values())
    scored = [r for r in frames if r.get("similarity") is not None]
    decs = run.tables["decisions"]
    switches = sum(1 for d in decs if d.get("mode") != d.get("prev_mode"))
    span_min = (decs[-1]["t"] - decs[0]["t"]) / 60.0 if len(decs) >= 2 else 0.0
    wins = [(t["t_start"], t["t_end"]) for t in run.tables["trials"] if str(t.get("cue") or "") == "impostor"]
    imp = [r for r in frames if any(a <= r["t_rx"] <= b for a, b in wins)]
    return {
        "background_share": (sum(1 for r in scored if r["similarity"] < tau_off) / len(scored)) if scored else None,
        "authorized_share": (sum(1 for r in frames if r.get("authorized")) / len(frames)) if frames else None,
        "search_decisions": sum(1 for d in decs if d.get("mode") == "SEARCH"),
        "search_entries": sum(1 for d in decs if d.get("mode") == "SEARCH" and d.get("prev_mode") != "SEARCH"),
        "mode_switches_per_min": (switches / span_min) if span_min > 0 else None,
        "impostor_authorized_share": (sum(1 for r in imp if r.get("authorized")) / len(imp)) if imp else None,
    }


def figures_table(before: Mapping[str, Any], after: Mapping[str, Any]) -> str:
    """A small text table of the ablation figures, recorded vs replayed."""
    def fmt(v: Any) -> str:
        if v is None:
            return "--"
        return f"{v:.3f}" if isinstance(v, float) else str(v)

    lines = [f"{'figure':28s} {'recorded':>10s} {'replay':>10s}"]
    for k in before:
        lines.append(f"{k:28s} {fmt(before[k]):>10s} {fmt(after.get(k)):>10s}")
    return "\n".join(lines)


def write_figures(path: Path, figures: Mapping[str, Any]) -> None:
    path.write_text(json.dumps(dict(figures), indent=2, sort_keys=True) + "\n", encoding="utf-8")
