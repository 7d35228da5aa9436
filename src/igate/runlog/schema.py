"""The run-record format: tables, columns, types, units, and the time definitions.

A run directory ``runs/<YYYYMMDDTHHMMSSZ>-<4 hex>/`` holds:

- ``manifest.json`` — written (atomically) **before arming**; never rewritten.
- ``schema.json`` — this module's tables rendered as JSON (every column's type,
  unit and meaning, plus :data:`TIME_DEFINITIONS`).
- one CSV table per stream (``<table>.csv``), header first, **flushed per row**, so
  a killed process loses at most the row it was writing.  Parquet cannot survive a
  kill, so it is offered only as an export.  ``pandas.read_csv(run / "frames.csv")``
  loads any table in one line.
- ``summary.json`` — written at a clean shutdown (counters, end time); absent after
  a crash, which the reader reports.

A run directory never contains a face template or an embedding.

Empty cells mean "not applicable on this row" (e.g. a throttled stage that did not
run has an empty cost column: it contributes no latency sample).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

SCHEMA_VERSION = 3

#: Columns each version added, per table (``load_run`` migrates older runs: a column a
#: run's version did not have reads as empty, i.e. "not applicable").  Version 2
#: (issue 17): the "not a gesture" answer ``OTHER`` may appear in ``gesture`` columns,
#: ``frames.gesture_reason`` says why a hand read ``OTHER``, and ``frames.faces_rejected``
#: counts face detections not embedded because they lie on a hand or lack face geometry.
#: A version-1 run never contains ``OTHER`` (it did not exist), so its rows need no
#: rewriting; only the two columns are added, empty.
COLUMNS_ADDED: dict[int, dict[str, tuple[str, ...]]] = {
    2: {"frames": ("gesture_reason", "faces_rejected")},
    # Version 3 (issue 16, command provenance): per-hand-track and per-face-track columns
    # (';'-separated lists aligned by position), and whose hand a decision's gesture came
    # from.  A version-1/2 run decided by presence (a_t alone): its rows need no rewriting,
    # the columns read as empty, and `igate replay` replays it under that rule.
    3: {"frames": ("hand_tracks", "hand_face_tracks", "hand_binding_scores", "hand_binding_details",
                   "hand_gestures", "hands_bound", "hands_unbound", "hands_operator", "binding_ms",
                   "face_tracks", "face_track_similarity", "face_track_authorized", "operator_track"),
        "decisions": ("gesture_hand_track", "gesture_face_track", "hand_bound", "hand_detail")},
}
#: The oldest run-schema version this IGate reads (through the migration above).
OLDEST_READABLE_VERSION = 1

#: The definitions every latency figure in IGate uses (foundation issue).
TIME_DEFINITIONS: dict[str, str] = {
    "clock": "all t_* columns are seconds on one monotonic clock (CLOCK_MONOTONIC, or the "
    "injected clock of a replay); wall time appears only in the manifest",
    "t_rx": "arrival of the last datagram of a frame",
    "frame_age_ms": "t_consume - t_rx",
    "camera_to_command_ms": "t_setpoint - t_rx, for the frame whose perception produced the setpoint",
    "transmit_wait_ms": "t_sent - t_setpoint",
    "rc_jitter_ms": "|t_send_i - (t_0 + i * 100 ms)|, i the sender's 100 ms grid slot of the transmission "
    "(t_0 the first slot; slots skipped while a blocking takeoff/land pauses the sender are not sent)",
    "every_nth": "'every 2nd/4th frame' counts consumed frames (consumed_index), not received ones",
    "throttled_stages": "a throttled stage contributes a latency sample only on frames where it ran",
    "dedup": "frames are deduplicated by sequence number before any rate is computed",
}


@dataclass(frozen=True)
class Column:
    name: str
    type: str  # "int" | "float" | "str" | "bool"
    unit: str  # "" when dimensionless
    doc: str


def _c(name: str, type_: str, unit: str, doc: str) -> Column:
    return Column(name, type_, unit, doc)


TABLES: dict[str, tuple[Column, ...]] = {
    "telemetry": (
        _c("t_rx", "float", "s", "receive time of the state packet"),
        _c("battery_pct", "int", "%", "bat"),
        _c("height_cm", "int", "cm", "h"),
        _c("tof_cm", "int", "cm", "tof"),
        _c("baro_m", "float", "m", "baro"),
        _c("yaw_deg", "int", "deg", "yaw (signed)"),
        _c("pitch_deg", "int", "deg", "pitch"),
        _c("roll_deg", "int", "deg", "roll"),
        _c("vgx", "int", "dm/s", "vgx (units undocumented by DJI)"),
        _c("vgy", "int", "dm/s", "vgy"),
        _c("vgz", "int", "dm/s", "vgz"),
        _c("templ_c", "int", "degC", "templ"),
        _c("temph_c", "int", "degC", "temph"),
        _c("motor_time_s", "int", "s", "time"),
        _c("agx", "float", "0.001 g", "agx"),
        _c("agy", "float", "0.001 g", "agy"),
        _c("agz", "float", "0.001 g", "agz"),
        _c("mid", "int", "", "mission pad id (-1/-2 when none)"),
    ),
    "frames": (
        _c("seq", "int", "", "frame sequence number from the link (unique per frame)"),
        _c("consumed_index", "int", "", "0-based index among consumed frames (throttling counts these)"),
        _c("t_rx", "float", "s", "arrival of the frame's last datagram"),
        _c("t_consume", "float", "s", "when the pipeline took the frame from the buffer"),
        _c("frame_age_ms", "float", "ms", "t_consume - t_rx"),
        _c("decode_ms", "float", "ms", "decoder cost"),
        _c("dropped_before", "int", "", "frames overwritten in the buffer since the previous consumed frame"),
        _c("hands_ran", "bool", "", "MediaPipe Hands ran on this frame"),
        _c("hand_ms", "float", "ms", "hand landmark cost (empty unless hands_ran)"),
        _c("n_hands", "int", "", "hands found (empty unless hands_ran)"),
        _c("handedness", "str", "", "Left|Right of the hand used"),
        _c("hand_scale", "float", "", "palm length in normalised image units"),
        _c("gesture", "str", "", "classifier output (CENTER..BACK, OTHER = a hand that is not a gesture, none); empty unless hands_ran"),
        _c("gesture_confidence", "float", "", "classifier confidence"),
        _c("rule_ms", "float", "ms", "rule classifier cost (only with classifier=rule, only when it ran)"),
        _c("svm_ms", "float", "ms", "SVM classifier cost (only with classifier=svm, only when it ran)"),
        _c("faces_ran", "bool", "", "MediaPipe face detection ran on this frame"),
        _c("face_ms", "float", "ms", "face detection cost (empty unless faces_ran)"),
        _c("n_faces", "int", "", "faces detected (empty unless faces_ran)"),
        _c("face_area_frac", "float", "", "largest face box area / frame area"),
        _c("face_cx", "float", "", "centre x of the largest face box, normalised (0 left, 1 right)"),
        _c("face_cy", "float", "", "centre y of the largest face box, normalised (0 top, 1 bottom)"),
        _c("embed_submitted", "int", "", "crops handed to the embedder process from this frame"),
        _c("similarity", "float", "", "S_t: highest cosine applied to the gate on this frame (empty if none)"),
        _c("detection_age_ms", "float", "ms", "age of the detection whose score was applied (t_apply - t_rx)"),
        _c("embed_ms", "float", "ms", "embedder cost of the applied score (in the embedder process)"),
        _c("authorized", "bool", "", "a_t after this frame"),
        _c("gate_reason", "str", "", "why a_t is what it is (opened, held, closed_k, closed_absence, ...)"),
        # schema 2 (issue 17)
        _c("gesture_reason", "str", "", "why the hand read OTHER (not_pointing, svm_class_other, svm_reject_far, ...); empty otherwise"),
        _c("faces_rejected", "int", "", "face detections not embedded: centre inside a hand box or no plausible face geometry (empty unless faces_ran)"),
        # issue 16 (schema 3): command provenance.  Lists are ';'-separated, one entry per
        # hand track seen on this hand frame (or per live face track), aligned by position.
        _c("hand_tracks", "str", "", "hand track ids seen on this frame (empty unless hands_ran)"),
        _c("hand_face_tracks", "str", "", "face track each hand is bound to ('' = not bound), aligned with hand_tracks"),
        _c("hand_binding_scores", "str", "", "binding score of each hand (0 when unbound), aligned with hand_tracks"),
        _c("hand_binding_details", "str", "", "which rule bound it (pose, temporal) or why not (ambiguous_geometry, ...), aligned"),
        _c("hand_gestures", "str", "", "each hand track's own classifier label, aligned with hand_tracks"),
        _c("hands_bound", "int", "", "hands bound to some face track (empty unless hands_ran)"),
        _c("hands_unbound", "int", "", "hands bound to no face track (empty unless hands_ran)"),
        _c("hands_operator", "int", "", "hands bound to the operator's face track (empty unless hands_ran)"),
        _c("binding_ms", "float", "ms", "hand -> person binding cost incl. any MediaPipe Pose run (empty unless hands_ran)"),
        _c("face_tracks", "str", "", "live face track ids after this step's identity update"),
        _c("face_track_similarity", "str", "", "cosine applied to each face track on this step ('' = none fresh), aligned"),
        _c("face_track_authorized", "str", "", "1/0: each face track's own gate, aligned with face_tracks"),
        _c("operator_track", "int", "", "the operator's face track (empty: none, or two tracks open = ambiguous)"),
    ),
    "decisions": (
        _c("t", "float", "s", "arbiter evaluation time (= t_setpoint)"),
        _c("source", "str", "", "frame | tick (10 Hz tick with no new frame)"),
        _c("seq", "int", "", "frame seq for source=frame"),
        _c("t_rx", "float", "s", "t_rx of that frame"),
        _c("camera_to_command_ms", "float", "ms", "t_setpoint - t_rx (source=frame only)"),
        _c("mode", "str", "", "BATTERY_FAILSAFE|LINK_LOST|GESTURE|FACE_FOLLOW|SEARCH|HOVER|..."),
        _c("prev_mode", "str", "", "mode before this decision"),
        _c("candidate_mode", "str", "", "M*: highest-priority mode whose condition holds"),
        _c("reason", "str", "", "machine-readable reason code"),
        _c("reason_text", "str", "", "human-readable reason"),
        _c("cmd_lr", "int", "rc", "roll: left(-)/right(+) -100..100"),
        _c("cmd_fb", "int", "rc", "pitch: back(-)/forward(+)"),
        _c("cmd_ud", "int", "rc", "throttle: down(-)/up(+)"),
        _c("cmd_yaw", "int", "rc", "yaw: ccw(-)/cw(+)"),
        _c("authorized", "bool", "", "a_t used by this decision"),
        _c("gesture", "str", "", "gesture used by this decision"),
        _c("battery_pct", "float", "%", "battery used by this decision"),
        _c("failsafe_threshold_pct", "float", "%", "battery failsafe threshold in force"),
        _c("telemetry_t_rx", "float", "s", "t_rx of the telemetry sample this decision used (empty: none)"),
        _c("airborne", "bool", "", "airborne as this decision saw it (telemetry h > 0 or tof > 30 cm)"),
        # issue 16 (schema 3): provenance of the gesture reading this decision saw
        _c("gesture_hand_track", "int", "", "hand track of the gesture reading the arbiter saw (empty: no hand)"),
        _c("gesture_face_track", "int", "", "face track that hand was bound to (empty: unbound)"),
        _c("hand_bound", "bool", "", "that hand is bound to the operator's face track now (a GESTURE command needs it)"),
        _c("hand_detail", "str", "", "why not: hand_not_bound, hand_not_operator, conflicting_operator_hands, not_a_gesture"),
    ),
    "commands": (
        _c("t_sent", "float", "s", "transmit time"),
        _c("channel", "str", "", "rc | sdk"),
        _c("text", "str", "", "the datagram as sent (the transmitted rc, after TTL and hover lock)"),
        _c("rc_index", "int", "", "i: the 100 ms grid slot of this RC transmission (rc only; see rc_jitter_ms)"),
        _c("t_setpoint", "float", "s", "compute time of the setpoint sent (rc only)"),
        _c("transmit_wait_ms", "float", "ms", "t_sent - t_setpoint (rc only)"),
        _c("rc_jitter_ms", "float", "ms", "|t_sent - (t_0 + i * period)| (rc only)"),
        _c("ttl_zeroed", "bool", "", "zeros sent because the setpoint was older than the TTL"),
        _c("suppressed", "bool", "", "hover lock: zeros transmitted instead of the logged command"),
        _c("logged_lr", "int", "rc", "setpoint before suppression/TTL"),
        _c("logged_fb", "int", "rc", ""),
        _c("logged_ud", "int", "rc", ""),
        _c("logged_yaw", "int", "rc", ""),
        _c("reply", "str", "", "reply text (sdk only)"),
        _c("t_reply", "float", "s", "reply receive time (sdk only)"),
        _c("outcome", "str", "", "ok | error | timeout | decided_from_state | no_reply_expected"),
    ),
    "trials": (
        _c("trial_id", "str", "", "unique id"),
        _c("kind", "str", "", "flight | ground | webcam | cued_hold"),
        _c("cue", "str", "", "cued class or scenario step"),
        _c("t_start", "float", "s", "window start"),
        _c("t_end", "float", "s", "window end"),
        _c("expected_transition", "str", "", "e.g. HOVER->GESTURE; empty for cued holds"),
        _c("notes", "str", "", "free text"),
    ),
    "narrator": (
        _c("t_decision", "float", "s", "time of the decision narrated"),
        _c("t_logged", "float", "s", "when the sentence was logged"),
        _c("backend", "str", "", "template | embedded | gguf:... | openai:..."),
        _c("source", "str", "", "model | template"),
        _c("sentence", "str", "", "the logged sentence"),
        _c("latency_ms", "float", "ms", "generation latency"),
        _c("timed_out", "bool", "", "the deadline cancelled generation"),
        _c("guard_rejected", "bool", "", "the fact guard rejected the model's sentence"),
        _c("guard_reason", "str", "", "why"),
        _c("queue_drops", "int", "", "decisions dropped from the queue so far"),
    ),
    "embeds": (
        _c("step_index", "int", "", "0-based identity step (= decisions row) on which the score was applied"),
        _c("t_apply", "float", "s", "time of that step (the gate's now)"),
        _c("seq_applied", "int", "", "frame seq of that step (empty on a 10 Hz tick without a frame)"),
        _c("det_seq", "int", "", "seq of the frame the face was detected on"),
        _c("det_t_rx", "float", "s", "t_rx of that frame"),
        _c("det_cx", "float", "", "face box centre x, normalised"),
        _c("det_cy", "float", "", "face box centre y, normalised"),
        _c("det_area_frac", "float", "", "face box area / frame area"),
        _c("score", "float", "", "cosine against the template (a score only: never an embedding)"),
        _c("compute_ms", "float", "ms", "the embedder process's cost for the job"),
    ),
    "video_index": (
        _c("au_index", "int", "", "0-based index of the access unit in video.h264"),
        _c("offset_b", "int", "B", "byte offset of the access unit in video.h264"),
        _c("size_b", "int", "B", "access unit size"),
        _c("t_rx", "float", "s", "arrival of its last datagram"),
        _c("n_datagrams", "int", "", "datagrams reassembled into it"),
        _c("is_idr", "bool", "", "holds an IDR slice"),
        _c("decoder_open", "int", "", "decoder open count when it was decoded (a watchdog reopen increments it)"),
        _c("seqs", "str", "", "frame seq(s) it decoded to, space-separated (empty: none)"),
    ),
    "events": (
        _c("t", "float", "s", "event time"),
        _c("kind", "str", "", "e.g. video_reconnect, link_rehandshake, failsafe, takeoff, land, error"),
        _c("detail", "str", "", "free text"),
    ),
}


def schema_document() -> dict[str, Any]:
    """The JSON written as ``schema.json``."""
    return {
        "schema_version": SCHEMA_VERSION,
        "format": "CSV, header first, one row per line, flushed per row; empty cell = not applicable",
        "time_definitions": TIME_DEFINITIONS,
        "tables": {
            name: [
                {"name": c.name, "type": c.type, "unit": c.unit, "doc": c.doc} for c in cols
            ]
            for name, cols in TABLES.items()
        },
    }


def columns(table: str) -> tuple[str, ...]:
    return tuple(c.name for c in TABLES[table])


def columns_missing_in(version: int, table: str) -> tuple[str, ...]:
    """Columns of ``table`` that a run written at schema ``version`` does not have."""
    out: list[str] = []
    for v, added in sorted(COLUMNS_ADDED.items()):
        if v > version:
            out.extend(added.get(table, ()))
    return tuple(out)



def columns_at(version: int, table: str) -> tuple[str, ...]:
    """The columns ``table`` had at schema ``version`` (what a run of that version holds)."""
    later = set(columns_missing_in(version, table))
    return tuple(c for c in columns(table) if c not in later)
