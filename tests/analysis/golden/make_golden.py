"""Writes the two small golden run directories under tests/analysis/golden/rundirs/.

Run with ``python tests/analysis/golden/make_golden.py`` (the committed files are its
output; ``test_golden_files_are_reproducible`` checks they still match).  Every row is
spelled out from the simple patterns below so the tests can compute the expected
figures by hand; the numbers are chosen for that, not for realism.

golden_rule  classifier=rule, hands every 2nd / faces every 4th consumed frame,
             21 frames (+1 duplicate row), one SEARCH episode, 6 trials, narrator via gguf.
golden_svm   classifier=svm (model file + preregistration), hands every frame, faces every
             2nd, 12 frames, a battery failsafe landing, 3 trials.
"""

from __future__ import annotations

import hashlib
import shutil
import sys
from pathlib import Path
from typing import Any

from igate.runlog import RunWriter, SCHEMA_VERSION

HERE = Path(__file__).resolve().parent

SVM_MODEL_BYTES = b"IGate golden-run stand-in for an SVM artifact: only its SHA-256 is checked.\n"
EMBEDDER_MODEL_BYTES = b"IGate golden-run stand-in for an embedder model: only its SHA-256 is checked.\n"


def _sha(b: bytes) -> str:
    return hashlib.sha256(b).hexdigest()


def _r(x: float) -> float:
    return round(x, 6)


def _manifest(*, classifier: dict[str, Any], embedder: dict[str, Any], config: dict[str, Any],
              prereg_sha256: str | None) -> dict[str, Any]:
    return {
        "schema_version": SCHEMA_VERSION,
        "created_utc": "2026-01-01T00:00:00Z",
        "config": config,
        "git": {"commit": "0" * 40, "dirty": False},
        "packages": {},
        "python": "3.11",
        "host": "golden",
        "os": "Linux",
        "cpu": "golden",
        "cpu_count": 2,
        "command_line": ["igate", "fly", "--golden"],
        "seeds": {"run": 0},
        "classifier": classifier,
        "embedder": embedder,
        "prereg_sha256": prereg_sha256,
        "biometric_data": {"raw_video": False},
    }


def _config(*, classifier: str, hands_n: int, faces_n: int, model_sha256: str = "") -> dict[str, Any]:
    return {
        "perception": {"hands_every_n": hands_n, "faces_every_n": faces_n},
        "gesture": {"classifier": classifier, "model_sha256": model_sha256},
        "identity": {"embedder": "dlib", "crop": "aligned", "dlib": {"tau_on": 0.95, "tau_off": 0.93}},
        "control": {"rc_rate_hz": 10.0, "battery_failsafe_pct": 15.0},
        "link": {"takeoff_done_height_cm": 20.0},
    }


def _telemetry(t: float, *, battery: int, height: int, yaw: int) -> dict[str, Any]:
    return {
        "t_rx": t, "battery_pct": battery, "height_cm": height, "tof_cm": height, "baro_m": 0.0,
        "yaw_deg": yaw, "pitch_deg": 0, "roll_deg": 0, "vgx": 0, "vgy": 0, "vgz": 0,
        "templ_c": 60, "temph_c": 62, "motor_time_s": 0, "agx": 0.0, "agy": 0.0, "agz": -1000.0, "mid": -1,
    }


def _sdk(t: float, text: str, *, reply: str | None, t_reply: float | None, outcome: str) -> dict[str, Any]:
    return {"t_sent": t, "channel": "sdk", "text": text, "reply": reply, "t_reply": t_reply, "outcome": outcome}


def _rc_rows(*, t0: float, n: int, jitter_ms: Any, wait_ms: Any) -> list[dict[str, Any]]:
    rows = []
    t_first = None
    for i in range(n):
        t_sent = _r(t0 + 0.1 * i + jitter_ms(i) / 1000.0)
        if t_first is None:
            t_first = t_sent
        t_set = _r(t_sent - wait_ms(i) / 1000.0)
        rows.append({
            "t_sent": t_sent, "channel": "rc", "text": "rc 0 0 0 0", "rc_index": i, "t_setpoint": t_set,
            "transmit_wait_ms": (t_sent - t_set) * 1000.0,
            "rc_jitter_ms": abs(t_sent - (t_first + i * 0.1)) * 1000.0,
            "ttl_zeroed": False, "suppressed": False,
            "logged_lr": 0, "logged_fb": 0, "logged_ud": 0, "logged_yaw": 0, "outcome": "no_reply_expected",
        })
    return rows


CMDS = {"HOVER": (0, 0, 0, 0), "FACE_FOLLOW": (0, 10, 0, 5), "SEARCH": (0, 0, 0, 13),
        "BATTERY_FAILSAFE": (0, 0, 0, 0)}
GESTURE_CMDS = {"UP": (0, 0, 65, 0), "LEFT": (-65, 0, 0, 0), "FORWARD": (0, 65, 0, 0), "BACK": (0, -65, 0, 0)}
REASONS = {"HOVER": "nothing_to_do", "FACE_FOLLOW": "face_authorized", "GESTURE": "gesture_authorized",
           "SEARCH": "nothing_seen", "BATTERY_FAILSAFE": "battery_low"}


def _decision(*, t: float, source: str, mode: str, prev: str | None, authorized: bool, gesture: str,
              battery: float, seq: int | None = None, t_rx: float | None = None) -> dict[str, Any]:
    lr, fb, ud, yaw = GESTURE_CMDS[gesture] if mode == "GESTURE" else CMDS[mode]
    return {
        "t": t, "source": source, "seq": seq, "t_rx": t_rx,
        "camera_to_command_ms": (t - t_rx) * 1000.0 if t_rx is not None else None,
        "mode": mode, "prev_mode": prev, "candidate_mode": mode, "reason": REASONS[mode],
        "reason_text": f"{mode.lower().replace('_', ' ')}: {REASONS[mode].replace('_', ' ')}",
        "cmd_lr": lr, "cmd_fb": fb, "cmd_ud": ud, "cmd_yaw": yaw, "authorized": authorized,
        "gesture": gesture, "battery_pct": battery, "failsafe_threshold_pct": 15.0,
    }


def _write(path: Path, manifest: dict[str, Any], tables: dict[str, list[dict[str, Any]]],
           summary: dict[str, Any]) -> None:
    if path.exists():
        shutil.rmtree(path)
    w = RunWriter.create(path.parent, name=path.name)
    with w:
        w.write_manifest(manifest)
        for name, rows in tables.items():
            for row in rows:
                w.write(name, row)
        w.write_summary(summary)


# --------------------------------------------------------------------------- golden_rule


def golden_rule(runs_dir: Path, embedder_sha: str) -> None:
    def battery(t: float) -> int:
        return 90 - int(t)

    telemetry = []
    for i in range(21):
        t = _r(0.5 * i)
        height = 0 if t < 3.0 else 30 if t == 3.0 else 80 if t <= 9.0 else 0
        yaw = {6.5: 150, 7.0: 175, 7.5: -160}.get(t, 140 if t <= 6.0 else -120)
        telemetry.append(_telemetry(t, battery=battery(t), height=height, yaw=yaw))

    seqs = [100, 101, 102, 103, 104, 106, 107, 108, 109, 110, 113] + list(range(114, 124))
    dropped = {5: 1, 10: 2}
    rule_ms = {4: 0.05, 6: 0.06, 8: 0.07, 10: 0.08, 12: 0.09, 14: 0.10, 16: 0.11}
    gestures = {4: "CENTER", 6: "UP", 8: "UP", 10: "UP", 12: "LEFT", 14: "LEFT", 16: "CENTER"}
    face_ms = {0: 10.0, 4: 11.0, 8: 12.0, 12: 13.0, 16: 14.0, 20: 15.0}
    scores = {5: (0.97, 100.0, 50.0), 9: (0.96, 110.0, 60.0), 13: (0.91, 120.0, 70.0), 17: (0.90, 130.0, 80.0)}
    frames, decisions = [], []
    prev = None
    for k in range(21):
        t_rx = _r(4.0 + 0.1 * k)
        t_consume = _r(t_rx + (2 + k % 5) / 1000.0)
        hands, faces = k % 2 == 0, k % 4 == 0
        hand = hands and 4 <= k <= 16
        sim = scores.get(k)
        f: dict[str, Any] = {
            "seq": seqs[k], "consumed_index": k, "t_rx": t_rx, "t_consume": t_consume,
            "frame_age_ms": (t_consume - t_rx) * 1000.0, "decode_ms": 1.0, "dropped_before": dropped.get(k, 0),
            "hands_ran": hands, "faces_ran": faces, "authorized": k >= 5,
            "gate_reason": "closed" if k < 5 else "opened" if k == 5 else "held",
        }
        if hands:
            f.update(hand_ms=20.0 + k, n_hands=1 if hand else 0, gesture=gestures.get(k, "none"))
        if hand:
            f.update(handedness="Right", hand_scale=0.2, gesture_confidence=1.0, rule_ms=rule_ms[k])
        if faces:
            nf = 1 if 4 <= k <= 16 else 0
            f.update(face_ms=face_ms[k], n_faces=nf, embed_submitted=nf)
            if nf:
                f["face_area_frac"] = 0.07
        if sim:
            f.update(similarity=sim[0], embed_ms=sim[1], detection_age_ms=sim[2])
        frames.append(f)
        if k == 6:
            frames.append(dict(f))  # a duplicated row: dedup by seq keeps the first
        mode = "HOVER" if k < 5 else "FACE_FOLLOW" if k < 8 else "GESTURE" if k < 16 else "FACE_FOLLOW"
        g = "UP" if 8 <= k < 12 else "LEFT" if 12 <= k < 16 else "none"
        t = _r(t_rx + (10 + k) / 1000.0)
        decisions.append(_decision(t=t, source="frame", seq=seqs[k], t_rx=t_rx, mode=mode, prev=prev,
                                   authorized=k >= 5, gesture=g, battery=battery(t)))
        prev = mode
    for i in range(25):
        t = _r(6.1 + 0.1 * i)
        mode = "SEARCH" if i < 20 else "HOVER"
        decisions.append(_decision(t=t, source="tick", mode=mode, prev=prev, authorized=False, gesture="none",
                                   battery=battery(t)))
        prev = mode

    commands = [
        _sdk(0.5, "command", reply="ok", t_reply=0.52, outcome="ok"),
        _sdk(0.7, "streamon", reply="ok", t_reply=0.72, outcome="ok"),
        _sdk(1.0, "takeoff", reply="ok", t_reply=3.0, outcome="ok"),
        *_rc_rows(t0=3.05, n=60, jitter_ms=lambda i: i % 4, wait_ms=lambda i: 1 + i % 3),
        _sdk(9.0, "land", reply="ok", t_reply=10.5, outcome="ok"),
    ]
    trials = [
        {"trial_id": "T1", "kind": "flight", "cue": "face", "t_start": 4.0, "t_end": 5.0,
         "expected_transition": "HOVER->FACE_FOLLOW"},
        {"trial_id": "T2", "kind": "flight", "cue": "UP", "t_start": 4.6, "t_end": 5.6,
         "expected_transition": "FACE_FOLLOW->GESTURE"},
        {"trial_id": "T3", "kind": "flight", "cue": "leave", "t_start": 5.5, "t_end": 8.5,
         "expected_transition": "FACE_FOLLOW->SEARCH"},
        {"trial_id": "T4", "kind": "flight", "cue": "return", "t_start": 8.5, "t_end": 9.5,
         "expected_transition": "SEARCH->HOVER", "notes": "window runs past the landing"},
        {"trial_id": "T5", "kind": "webcam", "cue": "UP", "t_start": 2.0, "t_end": 3.0,
         "expected_transition": "HOVER->GESTURE", "notes": "no decision in the window: fails"},
        {"trial_id": "T6", "kind": "cued_hold", "cue": "UP", "t_start": 5.0, "t_end": 5.5,
         "expected_transition": ""},
    ]
    narrator = []
    for t, lat, to, gr in ((4.515, 800.0, False, False), (4.818, 2000.0, True, False),
                           (5.6, 1200.0, False, True), (6.1, 600.0, False, False), (8.1, 900.0, False, False)):
        narrator.append({
            "t_decision": t, "t_logged": _r(t + lat / 1000.0), "backend": "gguf:golden.gguf",
            "source": "template" if (to or gr) else "model", "sentence": "The drone holds position.",
            "latency_ms": lat, "timed_out": to, "guard_rejected": gr,
            "guard_reason": "battery figure contradicts telemetry" if gr else None, "queue_drops": 0,
        })
    events = [
        {"t": 1.0, "kind": "takeoff", "detail": "takeoff sent"},
        {"t": 5.0, "kind": "video_reconnect", "detail": "no frame for 2 s: decoder reopened"},
        {"t": 5.2, "kind": "video_reconnect", "detail": "no frame for 2 s: decoder reopened"},
        {"t": 9.0, "kind": "land", "detail": "land sent"},
    ]
    manifest = _manifest(
        classifier={"name": "rule", "model_path": None, "model_sha256": None, "feature_variant": None},
        embedder={"name": "dlib", "model_path": "models/embedder.bin", "model_sha256": embedder_sha,
                  "crop": "aligned"},
        config=_config(classifier="rule", hands_n=2, faces_n=4),
        prereg_sha256=None,
    )
    _write(runs_dir / "golden_rule", manifest,
           {"telemetry": telemetry, "frames": frames, "decisions": decisions, "commands": commands,
            "trials": trials, "narrator": narrator, "events": events},
           {"frames": 22, "decisions": len(decisions), "t_end": 10.5})


# --------------------------------------------------------------------------- golden_svm


def golden_svm(runs_dir: Path, svm_sha: str, embedder_sha: str, prereg_sha: str) -> None:
    def battery(t: float) -> int:
        return 17 if t < 21.0 else 16 if t < 22.0 else 15 if t < 23.0 else 14

    telemetry = []
    yaws = {22.4: 178, 22.5: -175, 22.6: -160}
    for i in range(71):
        t = _r(18.0 + 0.1 * i)
        height = 0 if t < 19.0 else 90 if t <= 23.0 else 0
        yaw = yaws.get(t, 170 if t <= 22.3 else -150)
        telemetry.append(_telemetry(t, battery=battery(t), height=height, yaw=yaw))

    seqs = [0, 1, 2, 3, 4, 5, 7, 8, 9, 10, 11, 12]
    svm_ms = {3: 0.80, 4: 0.82, 5: 0.84, 6: 0.86, 7: 0.88, 8: 0.90, 9: 0.92}
    scores = {1: (0.96, 90.0, 40.0), 5: (0.94, 95.0, 45.0), 9: (0.92, 100.0, 50.0)}
    frames, decisions = [], []
    prev = None
    for k in range(12):
        t_rx = _r(20.0 + 0.2 * k)
        t_consume = _r(t_rx + 0.005)
        faces = k % 2 == 0
        hand = 3 <= k <= 9
        g = ("FORWARD" if k <= 7 else "BACK") if hand else "none"
        f: dict[str, Any] = {
            "seq": seqs[k], "consumed_index": k, "t_rx": t_rx, "t_consume": t_consume,
            "frame_age_ms": (t_consume - t_rx) * 1000.0, "decode_ms": 1.5, "dropped_before": 1 if k == 6 else 0,
            "hands_ran": True, "hand_ms": 20.0 + k, "n_hands": 1 if hand else 0, "gesture": g,
            "faces_ran": faces, "authorized": k >= 1, "gate_reason": "closed" if k < 1 else "opened" if k == 1 else "held",
        }
        if hand:
            f.update(handedness="Left", hand_scale=0.25, gesture_confidence=0.9, svm_ms=svm_ms[k])
        if faces:
            nf = 1 if k <= 8 else 0
            f.update(face_ms=10.0 + k / 2, n_faces=nf, embed_submitted=nf)
            if nf:
                f["face_area_frac"] = 0.08
        if k in scores:
            s = scores[k]
            f.update(similarity=s[0], embed_ms=s[1], detection_age_ms=s[2])
        frames.append(f)
        mode = "GESTURE" if 3 <= k <= 9 else "HOVER"
        t = _r(t_rx + (30 + 2 * k) / 1000.0)
        decisions.append(_decision(t=t, source="frame", seq=seqs[k], t_rx=t_rx, mode=mode, prev=prev,
                                   authorized=k >= 1, gesture=g if mode == "GESTURE" else "none",
                                   battery=battery(t)))
        prev = mode
    for i in range(9):
        t = _r(22.3 + 0.1 * i)
        mode = "SEARCH" if i < 4 else "BATTERY_FAILSAFE"
        decisions.append(_decision(t=t, source="tick", mode=mode, prev=prev, authorized=False, gesture="none",
                                   battery=battery(t)))
        prev = mode

    commands = [
        _sdk(18.0, "command", reply="ok", t_reply=18.01, outcome="ok"),
        _sdk(18.2, "streamon", reply="ok", t_reply=18.21, outcome="ok"),
        _sdk(18.5, "takeoff", reply=None, t_reply=None, outcome="decided_from_state"),
        *_rc_rows(t0=20.05, n=20, jitter_ms=lambda i: 2 * (i % 2), wait_ms=lambda i: 4),
        _sdk(22.8, "land", reply="ok", t_reply=24.2, outcome="ok"),
    ]
    trials = [
        {"trial_id": "U1", "kind": "flight", "cue": "FORWARD", "t_start": 20.0, "t_end": 21.0,
         "expected_transition": "HOVER->GESTURE"},
        {"trial_id": "U2", "kind": "flight", "cue": "battery", "t_start": 22.5, "t_end": 23.5,
         "expected_transition": "SEARCH->BATTERY_FAILSAFE", "notes": "opened across the failsafe landing"},
        {"trial_id": "U3", "kind": "flight", "cue": "leave", "t_start": 19.0, "t_end": 20.5,
         "expected_transition": "GESTURE->SEARCH", "notes": "no such transition: fails"},
    ]
    narrator = [
        {"t_decision": 20.636, "t_logged": 20.637, "backend": "template", "source": "template",
         "sentence": "Gesture FORWARD from the operator.", "latency_ms": 0.1, "timed_out": False,
         "guard_rejected": False, "queue_drops": 0},
        {"t_decision": 22.7, "t_logged": 22.701, "backend": "template", "source": "template",
         "sentence": "Battery at 15%: landing.", "latency_ms": 0.1, "timed_out": False,
         "guard_rejected": False, "queue_drops": 0},
    ]
    events = [
        {"t": 18.5, "kind": "takeoff", "detail": "takeoff sent; decided from state"},
        {"t": 22.7, "kind": "failsafe", "detail": "battery 15% <= 15%"},
        {"t": 22.8, "kind": "land", "detail": "failsafe landing"},
    ]
    manifest = _manifest(
        classifier={"name": "svm", "model_path": "models/gesture_svm.bin", "model_sha256": svm_sha,
                    "feature_variant": "image"},
        embedder={"name": "dlib", "model_path": "models/embedder.bin", "model_sha256": embedder_sha,
                  "crop": "aligned"},
        config=_config(classifier="svm", hands_n=1, faces_n=2, model_sha256=svm_sha),
        prereg_sha256=prereg_sha,
    )
    _write(runs_dir / "golden_svm", manifest,
           {"telemetry": telemetry, "frames": frames, "decisions": decisions, "commands": commands,
            "trials": trials, "narrator": narrator, "events": events},
           {"frames": 12, "decisions": len(decisions), "t_end": 24.2})


def prereg_text(svm_sha: str) -> str:
    return (
        "# Golden preregistration (test fixture)\n"
        "primary_metric: per-hold accuracy\n"
        f"model_sha256: {svm_sha}\n"
    )


def main(root: Path = HERE) -> None:
    (root / "models").mkdir(parents=True, exist_ok=True)
    (root / "models" / "gesture_svm.bin").write_bytes(SVM_MODEL_BYTES)
    (root / "models" / "embedder.bin").write_bytes(EMBEDDER_MODEL_BYTES)
    svm_sha, emb_sha = _sha(SVM_MODEL_BYTES), _sha(EMBEDDER_MODEL_BYTES)
    prereg = prereg_text(svm_sha).encode()
    (root / "prereg_svm.md").write_bytes(prereg)
    runs = root / "rundirs"
    runs.mkdir(exist_ok=True)
    golden_rule(runs, emb_sha)
    golden_svm(runs, svm_sha, emb_sha, _sha(prereg))


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else HERE)
