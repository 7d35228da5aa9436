"""The one mapping from IGate's records to Rerun entities.

Timelines (every entity is logged on the ones that apply to it):

- ``frame`` -- the video frame sequence number ``seq`` (frames, hands, faces, the video);
- ``t`` -- the run's clock in seconds (``t_rx`` of a frame, ``t`` of a decision, ``t_sent``
  of a command, ``t_rx`` of telemetry), logged as a duration.

Entities:

==============================  ==========================================================
``camera/video``                the Tello's own H.264 access units as a ``VideoStream``
                                (0.7 ms per frame to log, ~60 KB per 90 emulator frames;
                                raw images would be ~47 MB per 3 s) -- or, for a file
                                camera, the file as an ``AssetVideo`` with one
                                ``VideoFrameReference`` per frame
``camera/hands/<i>``            the 21 MediaPipe hand landmarks in pixels, joined by the
                                hand skeleton (a static ``AnnotationContext``)
``camera/faces``                face boxes in pixels, labelled with track, similarity and
                                authorization where known
``decision``                    mode and reason per decision, as a text log
``rc/{lr,fb,ud,yaw}``           the arbiter's setpoint per decision (``cmd_*``)
``wire/{lr,fb,ud,yaw}``         what the RC sender transmitted (``logged_*`` of ``commands``)
``telemetry/{height_cm,yaw_deg,battery_pct}``  scalars per state packet
``gate/{similarity,tau_on,tau_off}``  S_t where a score was applied, with the embedder's
                                thresholds as lines (config of the run)
``gate/authorized``             a_t per frame (1/0)
``binding``                     per hand frame, each hand track: its gesture, the face track
                                it is bound to (marked when it is the operator's) or why not
                                (issue 16), as a text log; ``binding/hands_operator`` the
                                count bound to the operator
``identity/tracks``             per face frame, each face track with its similarity and
                                authorization, the operator's marked, as a text log
``trials/<id>``                 1 inside the trial's window, 0 at its end (a span), with the
                                cue as a text log at its start
``events``                      the run's events as a text log
==============================  ==========================================================
"""

from __future__ import annotations

from typing import Any, Iterable, Mapping, Sequence

import numpy as np

from igate.viewer import import_rerun

#: MediaPipe Hands' 21-joint skeleton (mp.solutions.hands.HAND_CONNECTIONS, fixed by the model).
HAND_JOINTS = (
    "wrist", "thumb_cmc", "thumb_mcp", "thumb_ip", "thumb_tip",
    "index_mcp", "index_pip", "index_dip", "index_tip",
    "middle_mcp", "middle_pip", "middle_dip", "middle_tip",
    "ring_mcp", "ring_pip", "ring_dip", "ring_tip",
    "pinky_mcp", "pinky_pip", "pinky_dip", "pinky_tip",
)
HAND_CONNECTIONS = (
    (0, 1), (1, 2), (2, 3), (3, 4), (0, 5), (5, 6), (6, 7), (7, 8), (5, 9), (9, 10), (10, 11), (11, 12),
    (9, 13), (13, 14), (14, 15), (15, 16), (13, 17), (0, 17), (17, 18), (18, 19), (19, 20),
)
HAND_CLASS_ID = 1
AXES = ("lr", "fb", "ud", "yaw")
#: Fixed colours (RGB) so a person -- and the browser test -- can tell the overlays apart.
AUTHORIZED_RGB = (0, 200, 0)
NOT_AUTHORIZED_RGB = (255, 128, 0)
HAND_RGB = (0, 160, 255)


def scored_face_labels(faces: Sequence[Any], *, similarity: float | None, authorized: bool | None) -> list[str]:
    """Labels for a frame's faces under the single-face gate: the scored face (the largest)
    carries S_t and a_t, every other face is just a face (never shown as authorized)."""
    labels = ["face"] * len(faces)
    if faces and authorized is not None:
        big = max(range(len(faces)), key=lambda i: faces[i].area_frac)
        auth = "authorized" if authorized else "not authorized"
        labels[big] = f"S={similarity:.3f} {auth}" if isinstance(similarity, float) else auth
    return labels


def _split(v: Any) -> list[str]:
    return [] if v is None or v == "" else str(v).split(";")


def _at(items: list[str], i: int) -> str:
    return items[i] if i < len(items) else ""


def _operator(row: Mapping[str, Any]) -> str | None:
    op = row.get("operator_track")
    return None if op in (None, "") else str(op)


def binding_text(row: Mapping[str, Any]) -> str:
    """One line per hand track of a hand frame: its gesture, the face track it is bound to (and
    whether that is the operator's), or why it is not: "hand 7 DOWN -> face 4 (operator), pose"."""
    hands = _split(row.get("hand_tracks"))
    if not hands:
        return ""
    faces, details, gestures = (_split(row.get(k)) for k in ("hand_face_tracks", "hand_binding_details", "hand_gestures"))
    op = _operator(row)
    out = []
    for i, h in enumerate(hands):
        f, g, d = _at(faces, i), _at(gestures, i), _at(details, i)
        who = f"face {f} (operator)" if f and f == op else (f"face {f}" if f else "not bound")
        out.append(f"hand {h} {g} -> {who}, {d}".replace("  ", " "))
    return "; ".join(out)


def face_tracks_text(row: Mapping[str, Any]) -> str:
    """The face tracks of a face frame: "track 4 S=0.9990 authorized (operator); track 5 S=0.8974"."""
    tracks = _split(row.get("face_tracks"))
    if not tracks:
        return ""
    sims, auth = _split(row.get("face_track_similarity")), _split(row.get("face_track_authorized"))
    op = _operator(row)
    out = []
    for i, t in enumerate(tracks):
        s, a = _at(sims, i), _at(auth, i)
        out.append(f"track {t}" + (f" S={s}" if s else "") + (" authorized" if a in ("1", "True", "true") else "")
                   + (" (operator)" if t == op else ""))
    return "; ".join(out)


def blueprint() -> Any:
    """The default layout: the camera (video, hands, faces in one 2-D view) beside the decision
    log, the RC setpoint, identity (S_t against tau_on/tau_off) and telemetry."""
    import rerun.blueprint as rrb

    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial2DView(origin="/camera", name="camera"),
            rrb.Vertical(
                rrb.TextLogView(origin="/decision", name="decisions"),
                rrb.TimeSeriesView(origin="/rc", name="RC setpoint"),
                rrb.TimeSeriesView(origin="/gate", name="identity"),
                rrb.TimeSeriesView(origin="/telemetry", name="telemetry"),
            ),
            column_shares=[3, 2],
        ),
        collapse_panels=True,
    )


def _num(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and np.isfinite(v)


class RerunLog:
    """Log IGate's records into one Rerun recording stream.

    Not thread-safe by itself: the offline export calls it from one thread, the live
    :class:`~igate.viewer.sink.RerunSink` from its own single thread.
    """

    def __init__(self, rec: Any, *, tau_on: float | None, tau_off: float | None) -> None:
        self.rr = import_rerun()
        self.rec = rec
        self.tau_on = tau_on
        self.tau_off = tau_off
        rr = self.rr
        rec.send_blueprint(blueprint())
        rec.log("camera/hands", rr.AnnotationContext([
            rr.ClassDescription(
                info=rr.AnnotationInfo(id=HAND_CLASS_ID, label="hand", color=HAND_RGB),
                keypoint_annotations=[rr.AnnotationInfo(id=i, label=n) for i, n in enumerate(HAND_JOINTS)],
                keypoint_connections=list(HAND_CONNECTIONS),
            )
        ]), static=True)
        rec.log("gate/tau_on", rr.SeriesLines(names="tau_on"), static=True)
        rec.log("gate/tau_off", rr.SeriesLines(names="tau_off"), static=True)
        rec.log("gate/similarity", rr.SeriesPoints(names="S_t", marker_sizes=3.0), static=True)
        self._video_started = False
        self._trial_open: set[str] = set()

    # ------------------------------------------------------------------ time

    def _at(self, *, t_s: float | None, seq: int | None = None) -> None:
        self.rec.reset_time()
        if seq is not None:
            self.rec.set_time("frame", sequence=int(seq))
        if t_s is not None and _num(t_s):
            self.rec.set_time("t", duration=float(t_s))

    # ------------------------------------------------------------------ video

    def access_unit(self, *, seq: int, t_s: float, data: bytes, is_idr: bool) -> None:
        """One H.264 access unit (Annex-B, as received) at the frame it decoded to."""
        rr = self.rr
        if not self._video_started:
            self.rec.log("camera/video", rr.VideoStream(codec=rr.VideoCodec.H264), static=True)
            self._video_started = True
        self._at(t_s=t_s, seq=seq)
        self.rec.log("camera/video", rr.VideoStream.from_fields(sample=np.frombuffer(data, dtype=np.uint8),
                                                                 is_keyframe=bool(is_idr)))

    def video_asset(self, path: str) -> list[int]:
        """A file camera's video as a static asset; returns its frames' timestamps (ns)."""
        asset = self.rr.AssetVideo(path=path)
        self.rec.log("camera/video", asset, static=True)
        return [int(t) for t in asset.read_frame_timestamps_nanos()]

    def video_frame(self, *, seq: int, t_s: float, video_ts_ns: int) -> None:
        self._at(t_s=t_s, seq=seq)
        self.rec.log("camera/video", self.rr.VideoFrameReference(nanoseconds=int(video_ts_ns)))

    # ------------------------------------------------------------------ perception

    def hands(self, *, seq: int, t_s: float, hands: Sequence[Any], width_px: int, height_px: int,
              labels: Sequence[str] | None = None, max_hands: int = 4) -> None:
        """Landmarks of every hand read on this frame (``HandReading``); clears unused slots."""
        rr = self.rr
        self._at(t_s=t_s, seq=seq)
        scale = np.array([width_px, height_px], dtype=np.float32)
        for i in range(max(max_hands, len(hands))):
            path = f"camera/hands/{i}"
            if i >= len(hands):
                self.rec.log(path, rr.Clear(recursive=False))
                continue
            pts = np.asarray(hands[i].landmarks_norm, dtype=np.float32)[:, :2] * scale
            label = labels[i] if labels is not None and i < len(labels) else str(hands[i].handedness)
            self.rec.log(path, rr.Points2D(pts, class_ids=HAND_CLASS_ID, keypoint_ids=list(range(len(pts))),
                                           labels=label, show_labels=False))

    def faces(self, *, seq: int, t_s: float, faces: Sequence[Any], labels: Sequence[str] | None = None,
              authorized: Sequence[bool] | None = None) -> None:
        """Face boxes (``FaceDetection``) with a label each (track, similarity, authorization);
        green for the authorized track, orange for every other face."""
        rr = self.rr
        self._at(t_s=t_s, seq=seq)
        if not faces:
            self.rec.log("camera/faces", rr.Clear(recursive=False))
            return
        boxes = np.array([f.box_px for f in faces], dtype=np.float32)
        lab = list(labels) if labels is not None else [f"face {f.score:.2f}" for f in faces]
        if authorized is None:
            authorized = ["authorized" in x and "not authorized" not in x for x in lab]
        colors = [AUTHORIZED_RGB if a else NOT_AUTHORIZED_RGB for a in authorized]
        self.rec.log("camera/faces", rr.Boxes2D(array=boxes, array_format=rr.Box2DFormat.XYWH, labels=lab,
                                                colors=colors, radii=2.0))

    # ------------------------------------------------------------------ tables

    def frame_row(self, row: Mapping[str, Any]) -> None:
        """A ``frames`` row: a_t, and S_t with the thresholds where a score was applied."""
        rr = self.rr
        self._at(t_s=row.get("t_rx"), seq=row.get("seq"))
        if row.get("authorized") is not None:
            self.rec.log("gate/authorized", rr.Scalars(1.0 if row["authorized"] else 0.0))
        if _num(row.get("similarity")):
            self.rec.log("gate/similarity", rr.Scalars(float(row["similarity"])))
            if self.tau_on is not None:
                self.rec.log("gate/tau_on", rr.Scalars(float(self.tau_on)))
            if self.tau_off is not None:
                self.rec.log("gate/tau_off", rr.Scalars(float(self.tau_off)))
        # Command provenance (schema 3, issue 16): whose hand each one is, who the operator is.
        text = binding_text(row)
        if text:
            self.rec.log("binding", rr.TextLog(text))
            self.rec.log("binding/hands_operator", rr.Scalars(float(row.get("hands_operator") or 0)))
        ident = face_tracks_text(row)
        if ident:
            self.rec.log("identity/tracks", rr.TextLog(ident))

    def decision(self, row: Mapping[str, Any]) -> None:
        """A ``decisions`` row: mode and reason as text, the setpoint as scalars."""
        rr = self.rr
        self._at(t_s=row.get("t"), seq=row.get("seq"))
        mode = str(row.get("mode") or "")
        text = f"{mode}: {row.get('reason_text') or row.get('reason') or ''}"
        if row.get("gesture") not in (None, "", "none"):
            text += f" [gesture {row['gesture']}]"
        level = rr.TextLogLevel.WARN if mode in ("BATTERY_FAILSAFE", "LINK_LOST", "VIDEO_STALE") else rr.TextLogLevel.INFO
        self.rec.log("decision", rr.TextLog(text, level=level))
        for axis in AXES:
            v = row.get(f"cmd_{axis}")
            if _num(v):
                self.rec.log(f"rc/{axis}", rr.Scalars(float(v)))

    def command(self, row: Mapping[str, Any]) -> None:
        """A ``commands`` row: transmitted RC as scalars; SDK commands as text."""
        rr = self.rr
        self._at(t_s=row.get("t_sent"))
        if row.get("channel") == "rc":
            for axis in AXES:
                v = row.get(f"logged_{axis}")
                if _num(v):
                    self.rec.log(f"wire/{axis}", rr.Scalars(float(v)))
        else:
            self.rec.log("events", rr.TextLog(f"sdk {row.get('text')} -> {row.get('reply') or row.get('outcome')}",
                                              level=rr.TextLogLevel.DEBUG))

    def telemetry(self, row: Mapping[str, Any]) -> None:
        rr = self.rr
        self._at(t_s=row.get("t_rx"))
        for col in ("height_cm", "yaw_deg", "battery_pct"):
            if _num(row.get(col)):
                self.rec.log(f"telemetry/{col}", rr.Scalars(float(row[col])))

    def trial(self, row: Mapping[str, Any]) -> None:
        """A trial as a span: 1 from ``t_start``, 0 at ``t_end``, the cue as text at its start."""
        rr = self.rr
        tid = rr.escape_entity_path_part(str(row.get("trial_id") or "trial"))
        if _num(row.get("t_start")):
            self._at(t_s=row["t_start"])
            self.rec.log(f"trials/{tid}", rr.Scalars(1.0))
            self.rec.log("events", rr.TextLog(f"trial {row.get('trial_id')} ({row.get('kind')}): {row.get('cue')}"))
        if _num(row.get("t_end")):
            self._at(t_s=row["t_end"])
            self.rec.log(f"trials/{tid}", rr.Scalars(0.0))

    def event(self, row: Mapping[str, Any]) -> None:
        rr = self.rr
        self._at(t_s=row.get("t"))
        level = rr.TextLogLevel.ERROR if row.get("kind") == "error" else rr.TextLogLevel.INFO
        self.rec.log("events", rr.TextLog(f"{row.get('kind')}: {row.get('detail') or ''}", level=level))

    def tables(self, tables: Mapping[str, Iterable[Mapping[str, Any]]]) -> dict[str, int]:
        """Every row of the run's tables; returns rows logged per table."""
        done: dict[str, int] = {}
        for name, fn in (("frames", self.frame_row), ("decisions", self.decision), ("commands", self.command),
                         ("telemetry", self.telemetry), ("trials", self.trial), ("events", self.event)):
            n = 0
            for row in tables.get(name, ()):
                fn(row)
                n += 1
            done[name] = n
        return done
