"""Typed configuration with the paper's deployed defaults.

Sources, in order of precedence (last wins):
  1. the defaults below (the paper's Table II and text; every number cites why);
  2. a TOML file (``--config FILE``), read with the stdlib ``tomllib``;
  3. repeated ``--set section.key=value`` overrides (values parsed as TOML scalars,
     falling back to a bare string).

Every value is validated on load; an invalid one raises :class:`ConfigError`
naming the key, the value and what is allowed.  The resolved configuration is
written into every run's manifest (``Config.to_dict()``).

Sections are frozen dataclasses.  Each field carries a ``spec`` in its metadata
(type, range or choices, unit, doc); validation and ``igate config show`` read it.
Add a parameter by adding a field with ``_f(...)`` to its section.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping, Sequence

from igate.errors import UserError


class ConfigError(UserError, ValueError):
    """An invalid configuration key or value (a user error: printed, never a traceback)."""


@dataclass(frozen=True)
class Spec:
    kind: type
    doc: str
    lo: float | None = None
    hi: float | None = None
    choices: tuple[Any, ...] | None = None
    lo_open: bool = False  # lo is exclusive
    nullable: bool = False
    allowed_text: str | None = None  # overrides the generated description
    numbers_as_str: bool = False  # a str field that also takes a number (e.g. svm_gamma)

    def allowed(self) -> str:
        if self.allowed_text:
            return self.allowed_text
        if self.choices is not None:
            return "one of " + ", ".join(repr(c) for c in self.choices)
        name = {bool: "a boolean", int: "an integer", float: "a number", str: "a string"}.get(
            self.kind, self.kind.__name__
        )
        if self.lo is not None and self.hi is not None:
            lb = "(" if self.lo_open else "["
            return f"{name} in {lb}{self.lo}, {self.hi}]"
        if self.lo is not None:
            return f"{name} {'>' if self.lo_open else '>='} {self.lo}"
        if self.hi is not None:
            return f"{name} <= {self.hi}"
        return name + (" or empty" if self.nullable else "")


def _f(default: Any, kind: type, doc: str, **kw: Any) -> Any:
    return field(default=default, metadata={"spec": Spec(kind=kind, doc=doc, **kw)})


# --------------------------------------------------------------------------- sections


@dataclass(frozen=True)
class PerceptionConfig:
    # Paper §III-A: "hands every second frame and faces every fourth" (consumed frames).
    hands_every_n: int = _f(2, int, "run MediaPipe Hands on every Nth consumed frame", lo=1, hi=100)
    faces_every_n: int = _f(4, int, "run MediaPipe face detection on every Nth consumed frame", lo=1, hi=100)
    # Faces run on consumed_index % faces_every_n == faces_phase.  Phase 1 interleaves them
    # with the hands frames (even indexes), so no frame pays for both detectors (~15 + ~6 ms).
    faces_phase: int = _f(1, int, "face detection runs on consumed frames with index % faces_every_n == faces_phase", lo=0, hi=99)
    # The paper's single-hand path: the perception returns one hand, never bound to a face.
    # Issue 16: 2 by default (the operator and one more hand in view); each hand is tracked and bound.
    max_num_hands: int = _f(2, int, "MediaPipe Hands max_num_hands", lo=1, hi=4)
    hand_model_complexity: int = _f(1, int, "MediaPipe Hands model_complexity", choices=(0, 1))
    min_hand_detection_confidence: float = _f(0.5, float, "MediaPipe Hands min_detection_confidence", lo=0.0, hi=1.0)
    min_hand_tracking_confidence: float = _f(0.5, float, "MediaPipe Hands min_tracking_confidence", lo=0.0, hi=1.0)
    # Full range: on the HaGRID photos it finds 20/20 faces against 12/20 for short range.
    face_model_selection: int = _f(1, int, "MediaPipe face detection model_selection (1 = full range)", choices=(0, 1))
    min_face_detection_confidence: float = _f(0.5, float, "MediaPipe face min_detection_confidence", lo=0.0, hi=1.0)
    # Legacy Hands keeps only the previous ROI (no timestamps, no smoothing): after a gap
    # longer than this the graph is reset and re-detects (0.5 s ~ 7 hand calls at 15 Hz).
    hand_retrack_gap_s: float = _f(0.5, float, "reset MediaPipe Hands tracking after a frame gap longer than this", lo=0.0, lo_open=True)
    # Issue 16: "igate" = igate/perception/hand_graph.py, MediaPipe's own subgraphs with palm
    # detection gated (below) and one landmark branch per hand run concurrently on the graph's
    # 2 executor threads; outputs equal "stock" (mp.solutions.hands) when the gate is 1 call.
    # bench/results/issue16-hands-20261218.md measures both side by side.
    hand_graph: str = _f("igate", str, "MediaPipe hand-tracking graph", choices=("igate", "stock"))
    # While >= 1 hand is tracked but fewer than max_num_hands, stock MediaPipe re-runs palm
    # detection (looking for one more hand) on every call: with the operator alone and 2 hands
    # allowed that is ~2.3x the cost of one hand.  Here it runs on every Nth call, or once T s of
    # frame time (t_rx) have passed since it last ran, whichever comes first; with no hand tracked
    # it runs on every call, as stock.  The price is seeing a second hand late, by at most 5 calls
    # = 0.33 s at the deployed 15 Hz hand rate (0.3 s at lower rates), and that fails closed: an
    # unseen hand issues nothing, and the tracked hand's binding rests on faces, not other hands.
    hand_palm_redetect_every_calls: int = _f(5, int, "igate hand graph: with some but fewer than max_num_hands tracked, palm detection every Nth call (1 = stock)", lo=1, hi=1000)
    hand_palm_redetect_after_s: float = _f(0.3, float, "igate hand graph: ... or once this much frame time has passed since it last ran", lo=0.0)
    # Parallel branches need a free second core: measured (bench/results/issue16-hands-*.md) they
    # cut two-hand calls toward one model pass when the other core is idle, and cost more than the
    # sequential loop when it is busy; the choice does not change any output.
    hand_landmark_parallel: bool = _f(True, bool, "igate hand graph: one landmark branch per hand, run concurrently (false = the stock sequential loop)")
    # Issue 17: face detections on hands are not embedded (igate.perception.face_filter, which
    # documents the data these were chosen on).  0.2 s = 3 frames at 15 Hz hands: the latest
    # hand is one frame older than the face frame (hands and faces run on alternate frames).
    face_on_hand_max_age_s: float = _f(0.2, float, "a face whose centre is inside a hand box seen this recently is not embedded", lo=0.0)
    face_min_eye_dist_frac: float = _f(0.15, float, "face geometry: min eye distance / face box width (real faces 0.19-0.45)", lo=0.0, hi=1.0)
    face_max_eye_dist_frac: float = _f(0.70, float, "face geometry: max eye distance / face box width", lo=0.0, hi=2.0)
    face_max_nose_eye_ratio: float = _f(1.6, float, "face geometry: max nose-to-eye-midpoint distance in eye distances (real 0.42-1.55)", lo=0.0, hi=10.0)


@dataclass(frozen=True)
class GestureConfig:
    classifier: str = _f("rule", str, "gesture classifier", choices=("rule", "svm"))
    model_path: str = _f("", str, "SVM artifact (.npz) for classifier=svm", nullable=True)
    model_sha256: str = _f("", str, "pin the SVM artifact's SHA-256 (hex); empty = no pin", nullable=True)
    # Paper §III-A: EMA alpha 0.35 on f_t, reset when the hand is lost.
    ema_alpha: float = _f(0.35, float, "rule: EMA smoothing factor on f_t", lo=0.0, hi=1.0, lo_open=True)
    theta_dir: float = _f(0.10, float, "rule: |v| component threshold, normalised image units", lo=0.0, hi=1.0)
    theta_scale: float = _f(0.18, float, "rule: |delta s_t| threshold for FORWARD/BACK", lo=0.0, hi=10.0)
    # As deployed, delta s_t is NOT divided by delta t (the paper's documented defect).
    scale_divide_by_dt: bool = _f(False, bool, "rule: divide delta s_t by delta t (fixes the paper's defect)")
    # With the fix, theta_scale keeps its meaning at the deployed cadence: delta s_t is
    # rescaled to this interval (hands every 2nd frame at 30 fps = 66.7 ms).
    scale_ref_dt_s: float = _f(0.0667, float, "rule: reference interval for scale_divide_by_dt", lo=0.0, hi=10.0, lo_open=True)
    feature_variant: str = _f("image", str, "SVM features", choices=("image", "scale_invariant", "kinivi2d"))
    mirror_left: bool = _f(False, bool, "scale_invariant: mirror left hands onto right")
    svm_C: float = _f(10.0, float, "SVM C", lo=0.0, hi=1e6, lo_open=True)
    svm_gamma: str = _f(
        "scale", str, "SVM gamma", allowed_text="'scale', 'auto' or a positive number", numbers_as_str=True
    )
    test_fraction: float = _f(0.25, float, "held-out fraction of the stratified split", lo=0.0, hi=1.0, lo_open=True)
    split_seed: int = _f(42, int, "stratified split seed", lo=0)
    samples_per_class: int = _f(400, int, "capture: frames recorded per class", lo=1, hi=100000)
    # 3 s lets a person change pose between cued classes at a webcam; 0 for recorded video.
    capture_cue_s: float = _f(3.0, float, "capture: seconds of cue before each class records", lo=0.0, hi=60.0)
    # Issue 17: the rule reads a direction only from a pointing hand (gesture.pose): digit
    # flexion = sum of the 3 joint angles, degrees.  Chosen on the bundled pointing photo
    # (index 23-32 deg, other fingers 179-199 deg at the demo's distances and 4 rotations)
    # and Google's victory/thumbs samples; see igate.gesture.pose for the table.
    pose_extended_max_deg: float = _f(60.0, float, "rule: open palm: a finger is extended when its flexion is <= this (deg)", lo=0.0, hi=360.0, lo_open=True)
    pose_extended_hold_max_deg: float = _f(75.0, float, "rule: an entered open palm keeps a finger extended up to this flexion (deg)", lo=0.0, hi=360.0, lo_open=True)
    pose_flexed_min_deg: float = _f(120.0, float, "rule: a finger is flexed when its flexion is >= this (deg)", lo=0.0, hi=360.0)
    pose_flexed_hold_min_deg: float = _f(100.0, float, "rule: an entered pose keeps a finger flexed down to this flexion (deg)", lo=0.0, hi=360.0)
    # The index of a pointing hand is judged at its knuckle (MCP) and along the finger (PIP +
    # DIP) apart: chosen on the full public Kazuhito00 keypoint.csv (Pointer vs Close rows),
    # see igate.gesture.pose; the photo's pointing hand has MCP 16-24 deg, PIP+DIP 6-11 deg.
    pose_index_mcp_max_deg: float = _f(75.0, float, "rule: a pointing index bends at most this at its knuckle (MCP angle, deg)", lo=0.0, hi=180.0, lo_open=True)
    pose_index_mcp_hold_max_deg: float = _f(90.0, float, "rule: an entered pointing pose keeps the index MCP angle up to this (deg)", lo=0.0, hi=180.0, lo_open=True)
    pose_index_distal_max_deg: float = _f(30.0, float, "rule: a pointing index is straight: PIP + DIP flexion at most this (deg)", lo=0.0, hi=360.0, lo_open=True)
    pose_index_distal_hold_max_deg: float = _f(45.0, float, "rule: an entered pointing pose keeps the index PIP + DIP flexion up to this (deg)", lo=0.0, hi=360.0, lo_open=True)
    # 2 readings = 133 ms at the deployed 15 Hz hand rate: one transitional frame never commands.
    pose_enter_readings: int = _f(2, int, "rule: consecutive readings a pose needs before it commands", lo=1, hi=100)
    # False reproduces the paper's rule as deployed (a direction from ANY hand): figures only.
    rule_intent: bool = _f(True, bool, "rule: read directions only from a pointing hand, CENTER from an open palm, else OTHER")
    # Issue 17: the SVM's open-set reject (igate.gesture.train.choose_reject_threshold), chosen
    # inside training on held-out sessions/blocks only, never on non-vocabulary data (blind).
    # auto: the strictest of 15 candidate keep quantiles (0.999 .. 0.90) under which every class
    # keeps >= svm_reject_min_class_acceptance of its held-out rows accepted; quantile: one
    # threshold keeping svm_reject_keep_quantile of held-out vocabulary rows.
    svm_reject: str = _f("auto", str, "SVM reject: how the k_max threshold is chosen on held-out rows", choices=("auto", "quantile", "off"))
    # 0.95 = the issue-17 acceptance target (>= 95% of vocabulary frames read as themselves).
    svm_reject_min_class_acceptance: float = _f(0.95, float, "SVM reject auto: held-out share of each class that must stay accepted", lo=0.0, hi=1.0, lo_open=True)
    svm_reject_keep_quantile: float = _f(0.99, float, "SVM reject quantile: share of held-out vocabulary rows the threshold keeps (0 = off)", lo=0.0, hi=1.0)
    svm_reject_blocks: int = _f(4, int, "SVM reject: contiguous per-class blocks held out in turn when training on one session", lo=2, hi=100)
    # Session 7: the SVM's finger-pattern gate (igate.gesture.svm, train.choose_pattern_gate):
    # a motion label whose 4-bit finger pattern (index..little extended) its class's training
    # rows do not show (share >= a min_share chosen on the reject's held-out folds, target
    # svm_reject_min_class_acceptance) reads OTHER.  off: artifacts trained without it.
    svm_pattern_gate: str = _f("auto", str, "SVM finger-pattern gate: learn the allowed finger patterns per motion class", choices=("auto", "off"))
    # One threshold, not the rule's extended/flexed pair (60 / 120 deg, a gap between): a
    # pattern needs every finger on one side.  90 deg is the midpoint; on the shipped
    # Kazuhito00 subset (39 Open, 39 Close rows, 2-D) all four fingers read as labelled on
    # 0.949 / 0.949 of rows at 90 (0.872 / 0.974 at 60, 1.000 / 0.923 at 120); on the demo's
    # pointing views index-only on 1.000 anywhere in 45-135 (extended <= 37, flexed >= 163).
    svm_pattern_extended_max_deg: float = _f(90.0, float, "SVM finger-pattern gate: a finger is extended at total flexion <= this (deg)", lo=0.0, hi=359.0, lo_open=True)


@dataclass(frozen=True)
class DlibEmbedderConfig:
    # Measured on 75 real photos of 18 people (shared/notes/face-verification.md): with
    # dlib's unit descriptors 0.55/0.45 admit every impostor; 0.95/0.93 gave 0/694 false
    # opens and 0/56 misses on stills.  Calibrate on drone video (igate calibrate-gate).
    tau_on: float = _f(0.95, float, "dlib: open the gate at cosine >= tau_on", lo=-1.0, hi=1.0)
    tau_off: float = _f(0.93, float, "dlib: scored crops below tau_off count toward closing", lo=-1.0, hi=1.0)
    # The same ResNet and weights either on onnxruntime (built from dlib's .dat at first use,
    # cached per user; 0.07x dlib-bin's time per face here, same descriptors to ~3e-7) or on
    # the dlib-bin wheel itself (the reference and the fallback if the ONNX build fails).
    backend: str = _f("onnx", str, "dlib ResNet implementation: onnxruntime build of the .dat, or dlib itself", choices=("onnx", "dlib"))
    # One intra-op thread: the embedder process gets one of the 2 cores, the control loop
    # and MediaPipe the other (2 threads were no faster per face here: 38.5 vs 34.7 ms at load 17).
    onnx_threads: int = _f(1, int, "onnx backend: onnxruntime intra-op threads of the embedder", lo=1, hi=64)
    cache_dir: str = _f("", str, "onnx backend: where the built .onnx is kept; empty = $XDG_CACHE_HOME/igate or ~/.cache/igate", nullable=True)


@dataclass(frozen=True)
class ArcfaceOnnxEmbedderConfig:
    # The paper's ArcFace MobileFaceNet (insightface w600k_mbf.onnx) operating point.
    tau_on: float = _f(0.55, float, "arcface_onnx: open threshold", lo=-1.0, hi=1.0)
    tau_off: float = _f(0.45, float, "arcface_onnx: close threshold", lo=-1.0, hi=1.0)
    model_path: str = _f("", str, "path to a user-supplied ArcFace ONNX model (e.g. w600k_mbf.onnx)", nullable=True)
    model_sha256: str = _f("", str, "pin the ONNX model's SHA-256 (hex); empty = no pin", nullable=True)


@dataclass(frozen=True)
class IdentityConfig:
    embedder: str = _f("dlib", str, "face embedder", choices=("dlib", "arcface_onnx"))
    # 'aligned' by default (EER 0.04% with dlib); 'padded' reproduces the paper's unaligned crop.
    crop: str = _f("aligned", str, "face crop", choices=("aligned", "padded"))
    padded_crop_margin: float = _f(0.2, float, "padded crop: margin added on each side, fraction of the box", lo=0.0, hi=2.0)
    enrol_n: int = _f(20, int, "enrolment: accepted crops averaged into the template (paper N=20)", lo=1, hi=1000)
    enrol_min_face_px: int = _f(40, int, "enrolment: minimum face box side in px", lo=8, hi=2000)
    enrol_min_score: float = _f(0.6, float, "enrolment: minimum detection score", lo=0.0, hi=1.0)
    enrol_min_sharpness: float = _f(10.0, float, "enrolment: minimum variance of the Laplacian on the crop", lo=0.0)
    enrol_timeout_s: float = _f(60.0, float, "enrolment: give up after this long", lo=0.0, lo_open=True)
    k: int = _f(3, int, "Schmitt trigger: consecutive scored crops below tau_off to close (shared)", lo=1, hi=100)
    # Paper: crops whose detection is older than 0.35 s are refused (stale-box fix).
    max_crop_age_s: float = _f(0.35, float, "refuse crops whose detection is older than this (Delta_max)", lo=0.0)
    # IGate addition: without it an operator who walks away leaves the gate open for anyone's hand.
    gate_absence_close_s: float = _f(2.0, float, "close the gate when no crop has been scored for this long", lo=0.0, lo_open=True)
    # 8: with dlib's onnx backend a job of 8 faces fits the job budget on an idle 2-core host.
    max_faces_embedded: int = _f(8, int, "embed at most this many of the fresh faces per detection", lo=1, hi=16)
    # A score counts only if its detection is <= max_crop_age_s (0.35 s) old when applied; a
    # detection may wait one job (pending) and then take one: 2 x 150 ms + ~30 ms detection
    # fits.  The worker sizes each job to this budget from the measured per-face cost.
    embed_job_budget_ms: float = _f(150.0, float, "embedder: faces per job = budget / measured cost per face (0 = always max_faces_embedded)", lo=0.0)
    # Issue 18 item 3: a dead embedder process is restarted (a dlib child loads in ~3 s);
    # a child that dies this many times in a row without producing a result is given up
    # on, and the run and the overlay say identity is lost (the gate stays closed).
    embedder_max_restarts: int = _f(3, int, "restarts of a dead embedder process before identity is declared lost", lo=0, hi=100)
    dlib: DlibEmbedderConfig = field(default_factory=DlibEmbedderConfig)
    arcface_onnx: ArcfaceOnnxEmbedderConfig = field(default_factory=ArcfaceOnnxEmbedderConfig)

    def thresholds(self) -> tuple[float, float]:
        """(tau_on, tau_off) of the selected embedder: thresholds belong to the embedder."""
        sub = getattr(self, self.embedder)
        return float(sub.tau_on), float(sub.tau_off)


@dataclass(frozen=True)
class ControlConfig:
    rc_rate_hz: float = _f(10.0, float, "RC transmit rate (paper: 10 Hz)", lo=1.0, hi=50.0)
    mode_hold_s: float = _f(1.2, float, "a mode is held at least this long before a higher one takes over", lo=0.0)
    mode_release_s: float = _f(0.8, float, "a mode is released after its condition is false this long", lo=0.0)
    face_hold_s: float = _f(2.0, float, "arbiter holds its face predicate across detection gaps", lo=0.0)
    search_after_s: float = _f(10.0, float, "nothing seen this long starts the search sweep", lo=0.0)
    search_duration_s: float = _f(28.0, float, "search sweep duration (one rotation at ~13 deg/s)", lo=0.0)
    search_yaw_rate_deg_s: float = _f(13.0, float, "search sweep yaw rate", lo=0.0, hi=100.0, lo_open=True)
    battery_failsafe_pct: float = _f(15.0, float, "battery at or below this lands, irreversibly per arming", lo=0.0, hi=100.0)
    # rho* = 0.075 of the frame area (face-box area / frame area): ~0.94 m standoff.
    follow_target_area_frac: float = _f(0.075, float, "face-follow target: face-box area / frame area", lo=0.0, hi=1.0, lo_open=True)
    follow_yaw_gain: float = _f(120.0, float, "face follow: yaw rc per unit of horizontal centre offset (frame widths)", lo=0.0)
    follow_throttle_gain: float = _f(120.0, float, "face follow: throttle rc per unit vertical offset (frame heights)", lo=0.0)
    follow_pitch_gain: float = _f(250.0, float, "face follow: pitch rc per unit of relative sqrt-area error", lo=0.0)
    follow_max_rc: int = _f(30, int, "face follow: |rc| limit per axis", lo=0, hi=100)
    follow_deadband_frac: float = _f(0.02, float, "face follow: centre offsets below this are zeroed", lo=0.0, hi=0.5)
    # A sustained command moves ~3.9 m in 6 s (the paper): 0.65 m/s.
    gesture_speed_m_s: float = _f(0.65, float, "gesture translation speed", lo=0.0, hi=5.0)
    # The emulator's (documented) body velocity at |rc| = 100; a real Tello is configured the same way.
    rc_full_scale_m_s: float = _f(1.0, float, "body speed at |rc| = 100", lo=0.0, hi=10.0, lo_open=True)
    rc_full_scale_yaw_deg_s: float = _f(100.0, float, "yaw rate at |rc| = 100", lo=0.0, hi=1000.0, lo_open=True)
    video_stale_hover_s: float = _f(0.5, float, "no new frame this long -> hover", lo=0.0)
    link_lost_land_s: float = _f(5.0, float, "telemetry or video lost this long -> land", lo=0.0)
    # Hands run on every 2nd frame: at the paper's 8.4 fps in flight a reading arrives every
    # ~0.24 s, so 0.5 s tolerates one missed hand inference and no more (= video_stale_hover_s).
    gesture_max_age_s: float = _f(0.5, float, "a hand reading older than this is no gesture", lo=0.0)

    def gesture_rc(self) -> int:
        """|rc| that gives gesture_speed_m_s (65 with the defaults)."""
        return int(round(min(100.0, 100.0 * self.gesture_speed_m_s / self.rc_full_scale_m_s)))

    def search_yaw_rc(self) -> int:
        """yaw rc that gives search_yaw_rate_deg_s (13 with the defaults)."""
        return int(round(min(100.0, 100.0 * self.search_yaw_rate_deg_s / self.rc_full_scale_yaw_deg_s)))


@dataclass(frozen=True)
class LinkConfig:
    drone_ip: str = _f("192.168.10.1", str, "the Tello's IPv4 address (a literal)")
    # 'auto' asks the kernel which local address routes to drone_ip (no packet is sent);
    # never a hard-coded wildcard.
    local_ip: str = _f("auto", str, "local IPv4 address to bind ('auto' = the route to drone_ip)")
    command_port: int = _f(8889, int, "drone command port", lo=1, hi=65535)
    local_command_port: int = _f(0, int, "local port for commands/replies (0 = ephemeral)", lo=0, hi=65535)
    state_port: int = _f(8890, int, "local telemetry port", lo=1, hi=65535)
    video_port: int = _f(11111, int, "local video port", lo=1, hi=65535)
    command_timeout_s: float = _f(7.0, float, "reply timeout for ordinary commands", lo=0.0, lo_open=True)
    read_timeout_s: float = _f(1.0, float, "reply timeout for read queries (battery? ...)", lo=0.0, lo_open=True)
    takeoff_timeout_s: float = _f(20.0, float, "reply timeout for takeoff/land", lo=0.0, lo_open=True)
    idempotent_retries: int = _f(3, int, "attempts for idempotent commands (command, streamon, reads)", lo=1, hi=20)
    rc_ttl_s: float = _f(0.3, float, "RC sender sends zeros once the setpoint is older than this", lo=0.0, lo_open=True)
    first_state_timeout_s: float = _f(3.0, float, "connect(): wait this long for the first state packet", lo=0.0, lo_open=True)
    video_watchdog_s: float = _f(2.0, float, "no new frame this long reopens the decoder", lo=0.0, lo_open=True)
    takeoff_done_height_cm: float = _f(20.0, float, "takeoff counts as done at h >= this (lost reply)", lo=0.0)
    # Lost motion reply: the state decides.  1 s of stable telemetry (10 packets at 10 Hz)
    # counts as "manoeuvre over"; 3 s without any movement after the send proves the
    # command was never executed (a real takeoff spins the motors within ~1 s).
    motion_settle_s: float = _f(1.0, float, "lost motion reply: telemetry stable this long = done", lo=0.0, lo_open=True)
    motion_not_started_s: float = _f(3.0, float, "lost motion reply: no movement this long after the send = not executed", lo=0.0, lo_open=True)
    rehandshake_after_s: float = _f(2.0, float, "telemetry silent this long re-sends command (+streamon)", lo=0.0, lo_open=True)
    # A frame whose size is an exact multiple of 1460 B has no short last datagram:
    # close it after this idle gap (under one 33 ms frame interval at 30 fps).
    video_idle_close_s: float = _f(0.02, float, "close a pending video access unit after this idle gap", lo=0.0, lo_open=True)
    # A receiver thread needs the GIL once per datagram: a main thread running pure
    # Python raised its stream latency from a median 6.6 to 43 ms; in a child process
    # ('process', igate/drone/video_process.py) 26 ms.  But with IGate's own pipeline
    # (MediaPipe releases the GIL) the extra process on 2 cores cost +1.5 ms
    # camera-to-command and +0.9 ms frame age, so the thread is the default.
    video_receiver: str = _f("thread", str, "where video is received and decoded (thread | process)",
                             choices=("thread", "process"))
    # The 10 Hz RC sender as a thread needs this process's GIL to wake and to return
    # from sendto(); with the pipeline running, sends waited up to a 5 ms switch
    # interval for it (p99 jitter 4.5-5.8 ms, single sends 20 ms late, bench/e2e.py).
    # 'process' (igate/drone/rc_process.py) has its own GIL.  Real-time clocks only;
    # a ManualClock keeps the thread.
    rc_sender: str = _f("process", str, "where the 10 Hz RC sender runs (process | thread)",
                        choices=("process", "thread"))
    # Issue 18 item 2: a hung host (SIGSTOP, deadlock) must not keep the aircraft hovering
    # on rc zeros forever.  The control loop sets a setpoint on every decision (>= 10 Hz),
    # each one a heartbeat; past this bound the sender goes silent and the Tello's own
    # auto-land (15 s after the last command) lands it.  1 s = 10 missed decisions, > 3x
    # rc_ttl_s; a shorter false trip costs nothing (a silence under 15 s is invisible to
    # the Tello and sending resumes at the next heartbeat), a longer bound only delays
    # the landing (bound + 15 s).  See igate/drone/rc.py for why silence and not `land`.
    # Issue 18 ("also measured"): 3 attempts refused to arm in 3 of 5 sessions under 50 %
    # reply loss.  8 attempts of read_timeout_s: 0.5^8 = 0.4 % per command at 50 % loss,
    # <= 8 s; telemetry / video completes command, battery? and streamon earlier (link.py).
    connect_attempts: int = _f(8, int, "attempts for the set-up commands command, battery? and streamon (completed early by telemetry / video)",
                               lo=1, hi=50)
    rc_heartbeat_timeout_s: float = _f(1.0, float, "RC sender stops transmitting (the Tello auto-lands 15 s later) once the pipeline's last heartbeat is older than this",
                                       lo=0.0, lo_open=True)
    # Landing on an interrupt / at shutdown (igate.drone.landing, issue 18.1): a takeoff in
    # progress (~2.7 s on the emulator, up to ~6 s on a Tello) refuses 'land', so it is
    # retried; 30 s covers a full takeoff plus a 0.8 m descent at 0.5 m/s with room for loss.
    land_retry_bound_s: float = _f(30.0, float, "every landing (failsafe, interrupt, shutdown): retry land for at most this long", lo=0.0, lo_open=True)
    land_retry_interval_s: float = _f(0.5, float, "every landing (failsafe, interrupt, shutdown): wait between refused land attempts", lo=0.0, lo_open=True)
    # > 1 s: the Tello's motor time counts whole seconds, so running motors change it within any longer window.
    land_ground_settle_s: float = _f(1.5, float, "telemetry on the ground with motor time unchanged this long = landed", lo=1.0, lo_open=True)
    # emergency (motors off) is a landing only this close to the ground: a 20 cm drop on the skids.
    emergency_land_max_height_cm: float = _f(20.0, float, "landing bound over: cut the motors only at or below this height", lo=0.0)


@dataclass(frozen=True)
class NarratorConfig:
    backend: str = _f("template", str, "template | embedded | gguf:PATH | openai:URL")
    queue_size: int = _f(8, int, "bounded drop-oldest queue of decisions to narrate", lo=1, hi=10000)
    deadline_s: float = _f(2.0, float, "generation deadline; the template is logged instead", lo=0.0, lo_open=True)
    max_tokens: int = _f(48, int, "generation length cap", lo=1, hi=4096)
    # One of the 2 cores: the control loop, perception and the embedder keep the other.
    n_threads: int = _f(1, int, "embedded/gguf: llama.cpp CPU threads", lo=1, hi=64)
    model_sha256: str = _f("", str, "gguf:PATH: pin the model's SHA-256 (hex); empty = no pin", nullable=True)
    openai_model: str = _f("", str, "openai:URL: the request's model name (e.g. an Ollama tag)", nullable=True)
    # The model only chooses among true phrasings (GBNF grammar / JSON-schema enums; docs/narrator.md).
    constrained: bool = _f(True, bool, "model backends: restrict output to phrasings built from the facts")


@dataclass(frozen=True)
class RunConfig:
    runs_dir: str = _f("runs", str, "where run directories are created")
    seed: int = _f(0, int, "global seed recorded in the manifest", lo=0)


@dataclass(frozen=True)
class TrackingConfig:
    """Face and hand tracks (igate/perception/tracks.py) and per-track identity (igate/identity/tracks.py).

    Sizes are in the detection's own size (face-box width for faces, palm length wrist-to-middle-MCP
    for hands), so the limits do not depend on range.  A track ends (and never comes back: a rejoin is
    a new id, which must reach tau_on again) on a gap or on a jump beyond these limits.
    """

    # Faces run every 4th frame (133 ms at 30 fps; ~0.48 s at the paper's 8.4 fps in flight):
    # 0.6 s survives one missed detection at 30 fps and none at 8.4 fps.
    face_max_gap_s: float = _f(0.6, float, "a face track ends when unmatched for longer than this", lo=0.0, lo_open=True)
    # 1 m/s sideways at 1.3 m in the emulator's 39 deg field is ~6 face widths/s: 0.8 fw per 133 ms.
    face_max_jump_widths: float = _f(1.0, float, "largest face-centre move between two matched detections, in face widths", lo=0.0, lo_open=True)
    face_max_scale_ratio: float = _f(1.5, float, "largest face-width ratio between two matched detections", lo=1.0, lo_open=True)
    # Rule 3 of perception/tracks.py: a match with a rival (another track or detection within the
    # limits) at <= this times its centre distance is a coin flip, so both start afresh.  2.0 keeps
    # faces 1.2 fw apart on their ids and refused the demo's swap (runner-up at 1.27x the winner).
    face_ambiguity_ratio: float = _f(2.0, float, "a face match is refused when a rival lies within this times its distance (0 = off)", lo=0.0)
    # Hands run every 2nd frame; 0.5 s = hand_retrack_gap_s = gesture_max_age_s (one missed inference at 8.4 fps).
    hand_max_gap_s: float = _f(0.5, float, "a hand track ends when unmatched for longer than this", lo=0.0, lo_open=True)
    # A palm (wrist to middle MCP) is ~0.09 m: 2 palms per 67 ms is ~2.7 m/s, faster than a gesture.
    hand_max_jump_sizes: float = _f(2.0, float, "largest wrist move between two matched readings, in palm lengths", lo=0.0, lo_open=True)
    # Same rule for hands (distances in palm lengths): two people's hands side by side ~1.5 palms
    # apart, each moving < 0.2 palms per 67 ms, keep their ids.
    hand_ambiguity_ratio: float = _f(2.0, float, "a hand match is refused when a rival lies within this times its distance (0 = off)", lo=0.0)
    hand_max_scale_ratio: float = _f(1.6, float, "largest palm-length ratio between two matched readings", lo=1.0, lo_open=True)
    # Authorization rides on the track between embeddings but lapses when its last confirming
    # (>= tau_on) fresh score is older than this: a swap the tracker merges keeps her
    # authorization for at most 2.0 s (= identity.gate_absence_close_s, today's bound).
    operator_confirm_max_age_s: float = _f(2.0, float, "operator track: authorization lapses this long after its last fresh score >= tau_on", lo=0.0, lo_open=True)


@dataclass(frozen=True)
class BindingConfig:
    """Hand -> person binding (igate/binding.py); lengths in face widths (fw) of the candidate face.

    Measured on 24 single-person real photos (shared images): wrist at dx -1.7..+3.1 fw and
    dy -0.7..+2.7 fw from the face centre; palm length / face width 0.33..0.69.
    """

    # Reach envelope: an ellipse centred envelope_centre_dy_fw below the face centre (the
    # shoulders), semi-axes reach_x_fw sideways, reach_up_fw up and reach_down_fw down.  An arm
    # (shoulder to wrist ~0.6 m) is ~4 face widths of ~0.15 m.
    envelope_centre_dy_fw: float = _f(1.0, float, "reach envelope centre below the face centre, face widths", lo=-5.0, hi=5.0)
    reach_x_fw: float = _f(4.5, float, "reach envelope half-width, face widths", lo=0.0, lo_open=True)
    reach_up_fw: float = _f(3.5, float, "reach envelope extent above its centre, face widths", lo=0.0, lo_open=True)
    reach_down_fw: float = _f(5.0, float, "reach envelope extent below its centre, face widths", lo=0.0, lo_open=True)
    # Same depth: palm length / face width was 0.33..0.69 on the photos; a hand held towards the
    # camera is larger, one much smaller is behind the person (another, farther person's).
    palm_face_ratio_min: float = _f(0.25, float, "smallest palm length / face width of a hand of that person", lo=0.0)
    palm_face_ratio_max: float = _f(1.2, float, "largest palm length / face width of a hand of that person", lo=0.0, lo_open=True)
    # Side: MediaPipe's label on the un-mirrored image puts a 'Right' hand on the image right of
    # its face; one photo crossed the midline by 0.67 fw (thumbs_up).
    cross_body_max_fw: float = _f(1.0, float, "a hand may cross its face's midline by at most this, face widths", lo=0.0)
    min_handedness_score: float = _f(0.8, float, "the side test applies only when MediaPipe's handedness score is at least this", lo=0.0, hi=1.0)
    # With one face in reach the binding's margin is its score; below this it is too close to the envelope's edge.
    min_margin: float = _f(0.05, float, "smallest score margin over the next face for a binding", lo=0.0, hi=1.0)
    # Geometry alone bound 8 of 225 real composite hands to the wrong person (bystanders whose
    # face the detector missed): by default every new binding needs body evidence.
    require_body_evidence: bool = _f(True, bool, "a new binding needs MediaPipe Pose evidence even with one face in reach")
    # Pose runs once per hand track that is not yet bound; an unbound track is re-probed at most this often.
    # Live flights run Pose on a worker thread (runtime/body_evidence.py); a positive nice puts
    # it below the flight loop.  Default 0: at +10 beside other busy processes (load 3-4) the
    # evidence took 1.9 s and the demo's side-by-side gesture ended unbound.
    pose_worker_nice: int = _f(0, int, "nice increment of the body-evidence thread (Pose) in a live flight; 0 = the loop's priority", lo=0, hi=19)
    pose_retry_s: float = _f(0.5, float, "re-run Pose for a hand track that is still unbound at most this often", lo=0.0)
    # Body evidence (MediaPipe Pose, full model, on a region around each candidate face).
    # Nose to face centre was <= 0.32 fw for 19 of 21 right poses on real composites; the
    # poses that latched onto a neighbour's body had their nose 0.35-0.48 fw away.
    pose_enabled: bool = _f(True, bool, "run MediaPipe Pose for hand tracks not yet bound (off: no body evidence, so no new binding unless require_body_evidence is false)")
    pose_nose_match_fw: float = _f(0.3, float, "a pose belongs to a face when its nose is within this of the face centre, face widths", lo=0.0, lo_open=True)
    pose_wrist_match_fw: float = _f(0.6, float, "a pose wrist meets the hand's wrist within this, face widths", lo=0.0, lo_open=True)
    pose_wrist_reject_fw: float = _f(1.5, float, "every other candidate's pose wrist must be at least this far, face widths", lo=0.0, lo_open=True)
    # Right matches on real composites bent the wrist by <= 33 deg (mostly <= 25); a third of
    # the wrong ones (another arm ending at the hand) pointed more than 60 deg away.
    pose_max_forearm_angle_deg: float = _f(60.0, float, "largest angle between the pose forearm (elbow to wrist) and the hand (wrist to middle MCP), degrees", lo=0.0, hi=180.0)
    # DOWN at face height: the wrist flexed towards the camera folds the hand back over a rising
    # forearm (the demo's operator: 150 deg); binding.py's _forearm_fits.  180 = off.
    pose_folded_wrist_min_deg: float = _f(120.0, float, "a hand pointing down from a rising forearm counts as on it when bent back at least this, degrees (180 = off)", lo=90.0, hi=180.0)
    # Session 7 (issue 16, arm evidence), measured and OFF.  A wrist Pose puts on the hand at the
    # end of a forearm foreshortened below this fraction of its upper arm in the image cannot
    # match the hand.  Chosen on validation set B (igate eval binding --split 1 --pairs 100): 2 of
    # its 8 bystander hands bound to the operator were her Pose bending an arm to a neighbour's
    # hand at her chin (forearm / upper arm 0.39 and 0.27: elbow ~1 fw from the shoulder, wrist
    # 0.3-0.4 fw beyond it; both composites of the same two photos); her own pose-bound
    # unambiguous hands (< 4.5 fw or on a face, 399): 1st percentile 0.50, median 0.92.  0.40-0.45
    # close both at the same cost on B (1 unambiguous operator hand each in <= 1, (3, 4.5] and
    # (4.5, 7] fw); 0.5 costs 3 more.  At 0.45 the fresh sets close nothing (bystander hands bound
    # C 4 -> 4, D 2 -> 2) and cost unambiguous operator hands: D (2, 3] fw 81.0 -> 78.6% (1 of 42,
    # 2.4 points), (4.5, 7] 94.2 -> 92.3%; C > 7 fw 91.9 -> 90.5%; A (2, 3] 87.1 -> 85.7%.  igate
    # demo with it on: 27/27 + 9/9 claims.  A fix for one pair of people, paid on every set: off
    # (docs/binding.md, session 7, with the arm features that did not separate the other leaks).
    pose_forearm_min_ratio: float = _f(0.0, float, "a pose wrist whose forearm (elbow to wrist) is shorter in the image than this times its upper arm (shoulder to elbow) cannot match the hand (0 = off; measured at 0.45)", lo=0.0)
    pose_min_visibility: float = _f(0.5, float, "pose wrist visibility needed to count as evidence", lo=0.0, hi=1.0)
    # A wrist Pose places at the hand but calls hidden (visibility 0.3-0.5) may bind it; it never
    # accounts a candidate away (block stays "unknown").  Session 6, igate eval binding (471
    # composites): 0.3 binds 3 more unambiguous operator hands, no bystander hand; 0.2 two
    # more again, also none (0.3 kept for margin).  = pose_min_visibility turns it off.
    pose_match_min_visibility: float = _f(0.3, float, "a pose wrist of at least this visibility may match the hand (below pose_min_visibility it still counts as unseen for ruling a person out)", lo=0.0, hi=1.0)
    # One candidate: her cell can cut her own arm (the other face's cell takes what is nearer to
    # it), and Pose then misses the arm.  The split exists so that another candidate's pose cannot
    # take her arm; with one candidate there is none, so Pose runs again on her whole region (other
    # faces greyed) when the cell pose did not bind.  Session 6, igate eval binding: unambiguous
    # operator hands bound 61/73/87% -> 71/86/90% in (1,2]/(2,3]/(3,4.5] fw, bystander hands bound
    # unchanged (0 besides composite 269, which the hidden-face re-check closes).
    pose_whole_region_single: bool = _f(True, bool, "a one-candidate hand its cell's pose did not bind gets a second Pose on the face's whole region (no cell split)")
    # Session 6b (igate eval binding --split 1 --pairs 100: 1142 composites disjoint from the tuning
    # set's 471): the session-6 rule bound 9 bystander hands there (0 on the tuning set).  Three
    # of them were a neighbour whose arm crosses into the operator's cell: her cell's pose (the arm
    # blanked) put her wrist >= 1.5 fw away and ruled her out, her whole-region pose put it on the
    # hand (0.23-0.63 fw).  Ruling a rival out only if her whole-region pose agrees closes them:
    # bystander hands bound 0/9/4 -> 0/6/3 on sets A/B/C (docs/binding.md, session 6b; C = --split
    # 1 --pairs 50, looked at only after the choice).  Off: on the demo's side-by-side frames (faces
    # 1.1 fw apart) both people's whole-region poses put a wrist on the operator's hand (0.17 and
    # 0.10 fw), so the operator beside the bystander was never obeyed (igate demo: 25/27 + 8/9 claims).
    rivals_block_on_whole_region: bool = _f(False, bool, "another candidate is ruled out only if her whole-region Pose (no cell split) also puts no wrist at the hand")
    # Session 8: the same, only for a rival whose own cell does not hold the hand's wrist (it is
    # nearer, in face widths, to another face): her cell's pose was blind there, so its wrists say
    # nothing about the hand.  Found on the demo's own side-by-side frames: with the aircraft
    # 1.2 deg off the operator's axis (inside the follow's deadband) the bystander's raised hand
    # lay in the operator's (nearer, larger) cell, the bystander's cell pose put her wrists at her
    # face (visibility 0.8, 2.1 fw from her hand: ruled out) and the operator's pose put a wrist
    # on it: her hand bound to the operator on 2 of 3 H.264 frames (docs/binding.md "Session 8").
    # igate eval binding, bystander hands bound A / B / C / D: 0 / 8 / 4 / 2 -> 0 / 5 / 3 / 2; the
    # operator's unambiguous hands unchanged (one candidate: no rival); all her hands bound,
    # (1,2] fw on A 36.0 -> 23.2% (two candidates now need both looks to agree); Pose calls +10%.
    rivals_block_outside_cell: bool = _f(True, bool, "another candidate whose cell does not hold the hand's wrist is ruled out only if her whole-region Pose also puts no wrist at the hand")
    # Session 9: a find of the hidden-face pass whose six keypoints do not look like a face (issue
    # 17's test, the perception.face_* constants) is no face.  That pass finds "faces" in raised
    # hands (google_sample_woman_hands.jpg) and refuses the operator's own far, unambiguous hands
    # (``unseen_face_in_reach``: 21 of B's 250 in (4.5, 7] fw).  igate eval binding, A / B / C / D:
    # bystander hands bound 0 / 5 / 3 / 1 unchanged; unambiguous operator hands bound +0 / +2 / +4 /
    # +3 (most of the hands it frees fall to ``pose_no_match`` next: her crossed forearms); Pose
    # calls on B 1857 -> 1867.  C 452, the hand session 7b's on-hand rule leaked (a real face behind
    # a hand), is still refused (``unseen_face_in_reach``).  ``recheck_face_geometry_all``: the plain
    # 3 fw re-check's finds too (measured, off: docs/binding.md "Session 9").
    recheck_face_geometry: bool = _f(True, bool, "re-check finds (hidden-face pass) whose keypoints do not look like a face are no face")
    recheck_face_geometry_all: bool = _f(False, bool, "with recheck_face_geometry: the plain close-up re-check's finds too, not only the hidden pass's")
    # One of the 9: the owner's face was kept out of the candidates by the side test alone (a
    # 'Left' hand 1.3 fw right of its face).  Making every face whose envelope holds the wrist
    # without the side test a rival Pose must rule out closes it (with both rules: B 5 -> 4, C 3) but drops
    # unambiguous operator hands bound on A to 48/51/70% in (1,2]/(2,3]/(3,4.5] fw: off.
    rivals_ignore_side: bool = _f(False, bool, "a face whose reach envelope holds the wrist when the side test is skipped must be ruled out by Pose like a candidate")
    # One of the 9: the re-check found the hidden owner's face but its box was 0.71 of the
    # candidate's (partly hidden), so its envelope missed the hand.  Judge a found face at least as
    # wide as the candidate (people side by side are at about the same depth), palm test off.
    # Bystander hands bound on A/B/C 0/9/4 -> 0/8/4 (0/6/3 -> 0/5/3 with the rule above); costs 1
    # unambiguous operator hand on A (<= 1 fw, 14.3 -> 11.4%).
    unseen_face_as_wide_as_candidate: bool = _f(True, bool, "a face the re-check finds is judged at least as wide as the candidate face, without the palm test")
    # Spurious hidden faces (session 7b, docs/binding.md): the hidden-face pass finds a "face" in
    # the raised hands above one photo's head and refuses the operator's own far hands (B / C 21 / 13
    # in (4.5, 7] fw).  Issue 17's face-on-hand rule: a found face whose centre lies in a hand's box
    # of the frame is that hand.  Risk: a hand held in front of a real face hides it (a leak).
    # Chosen on B (bystander hands bound 8 in every variant): the hidden pass's finds only, box not
    # grown: 11 more unambiguous operator hands bound, 750 -> 761 of 954 (<= 1 fw 22.2 -> 24.7%,
    # (4.5, 7] 90.0 -> 91.6%); every find: 1 more, in "hand on the other's face"; the box grown by
    # 0.25: 12 more, all in <= 2 fw or on a face and all hands another real face is in reach of
    # (bound on the true faces: 705 in all three), i.e. it drops real neighbours' faces: 0.
    # Then fresh set C (--split 1 --pairs 50): 1 bystander hand more bound to the operator (4 -> 5,
    # composite 452, 1.38 fw: the owner's face missed frame-wide, the hidden pass's find centred in a
    # hand box was her), D 2 -> 2.  The rule leaks: off (the hidden-only, ungrown variant documented).
    unseen_face_not_on_hand: bool = _f(False, bool, "a face the re-check finds whose centre lies inside a hand's landmark box of the frame is not a face (it does not unbind)")
    unseen_face_on_hand_hidden_only: bool = _f(True, bool, "the on-hand rule applies only to the hidden-face pass's finds (tracked faces greyed), not the plain re-check's")
    unseen_face_on_hand_grow_frac: float = _f(0.0, float, "the hand box is grown by this fraction of its width / height on every side for the on-hand rule", lo=0.0)
    # A hand over a face (session 6b).  On validation sets B / C (igate eval binding --split 1
    # --pairs 100 / 50) 2 of the 8 and 3 of the 4 bystander hands bound to the operator had their wrist on
    # her face or just below it (0.8-1.0 fw below its centre, within 0.43 fw of it sideways: the
    # bystander's hand held up in front of her chin, or beside it), and Pose extended her arm to
    # it.  A hand there hides the face it is over, and whose hand it is cannot be told from that
    # face's geometry: a hand whose wrist lies in a face box (any face, its own too) widened to
    # half_width each side of its centre and extended below_fw below it is not bound (detail
    # hand_over_face).  On, bystander hands bound A/B/C 0/8/4 -> 0/6/1 (the 6 / 1 left are not over
    # a face: their owners' faces no detector finds); operator hands bound lose 0-3 per bin.
    # below 0.5 keeps C's two (wrists 1.00 fw below the centre of a 1 fw box); 0.6 takes them.
    # The box test (hand box covering >= min_cover of a face box) closes 1-2 of B's and costs
    # far more (>= 0.25: unambiguous operator hands bound on B, (3, 4.5] fw, 216 -> 201 of 228;
    # the operator's own hand beside her face overlaps its box): off (0).  The rule itself is OFF
    # by default: it refuses the demo operator's own LEFT, RIGHT (pointing across her chest at face
    # height) and DOWN (beside her face) gestures, igate demo --speed 0.5: 24/27 + 9/9 claims
    # (gesture-episodes, -left-, -down-moves not reproduced).  docs/binding.md.
    hand_over_face_refuse: bool = _f(False, bool, "a hand whose wrist lies over a face (its box, or the chin below it) is not bound")
    hand_over_face_half_width_fw: float = _f(0.5, float, "the over-face zone's half-width about the face centre, face widths", lo=0.0)
    hand_over_face_below_fw: float = _f(0.6, float, "the over-face zone extends this far below the face box (chin, neck), face widths", lo=0.0)
    hand_over_face_min_cover: float = _f(0.0, float, "also refuse a hand whose box covers at least this fraction of a face box (0 = off)", lo=0.0, hi=1.0)
    # Each person's pose sees only her own cell: pixels nearer (in face widths) to another face
    # are blanked before Pose runs.  Without it BlazePose put the bystander's head on the
    # operator's arm in the demo's side-by-side frames (her elbow 2.2 fw from the bystander's face).
    pose_split_cells: bool = _f(True, bool, "blank the pose region's pixels nearer (in face widths) to another face than to this one")
    # A wrist Pose places outside the frame is not the in-frame hand: evidence against that
    # person, where an in-frame wrist of low visibility stays unknown (it could be the hand).
    pose_outside_is_absent: bool = _f(True, bool, "a pose wrist estimated outside the frame counts as evidence the in-frame hand is not that person's")
    # The owner of a wrongly bound hand was, in every case looked at, a person whose face the
    # frame-wide detector missed: re-detect faces on a square around each candidate face (0 = off).
    face_recheck_fw: float = _f(3.0, float, "half-side of the square around a candidate face re-checked for faces no track has, face widths (0 = off)", lo=0.0)
    # A face behind or beside hers that her own face hides from the detector (composite 269: the
    # bystander's face 0.8 fw behind the operator's, one box found, and the bystander's raised
    # hand bound to her).  With every tracked face greyed out, MediaPipe's short-range model on a
    # square of 2 x 1.5 fw found it (full range and 3 fw squares did not).  Greying leaves
    # half-faces at the grey box's edge (0.6 fw from it, 71 of 125 such finds spurious), so a
    # hidden face counts only if found again on the 2 x 2.0 fw square (centres within 0.25 of its
    # width) and at least 0.7 fw from every tracked face: 35 real, 7 spurious finds on the 471
    # composites of igate eval binding (session 6).  0 = off.
    face_recheck_hidden_fw: float = _f(1.5, float, "half-side of the square, tracked faces greyed, re-checked for a face hidden beside a candidate's (short-range model), face widths (0 = off)", lo=0.0)
    face_recheck_hidden_confirm_fw: float = _f(2.0, float, "half-side of the second square a hidden face must be found on too, face widths", lo=0.0)
    face_recheck_hidden_min_fw: float = _f(0.7, float, "a hidden face counts only this far from every tracked face (in that face's widths)", lo=0.0)
    # Region around a face track given to Pose: the reach envelope plus margin (face widths).
    pose_region_margin_fw: float = _f(1.0, float, "margin added around the reach envelope for the pose region, face widths", lo=0.0)


@dataclass(frozen=True)
class Config:
    perception: PerceptionConfig = field(default_factory=PerceptionConfig)
    gesture: GestureConfig = field(default_factory=GestureConfig)
    identity: IdentityConfig = field(default_factory=IdentityConfig)
    control: ControlConfig = field(default_factory=ControlConfig)
    link: LinkConfig = field(default_factory=LinkConfig)
    narrator: NarratorConfig = field(default_factory=NarratorConfig)
    run: RunConfig = field(default_factory=RunConfig)
    tracking: TrackingConfig = field(default_factory=TrackingConfig)
    binding: BindingConfig = field(default_factory=BindingConfig)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    def get(self, dotted: str) -> Any:
        obj: Any = self
        for part in dotted.split("."):
            obj = getattr(obj, part)
        return obj


# --------------------------------------------------------------------------- loading


def _is_section(tp: Any) -> bool:
    return dataclasses.is_dataclass(tp)


def _section_types(cls: type) -> dict[str, Any]:
    import typing

    return typing.get_type_hints(cls)


def _coerce(key: str, value: Any, spec: Spec) -> Any:
    def bad(extra: str = "") -> ConfigError:
        return ConfigError(
            f"invalid configuration value for {key!r}: {value!r}; expected {spec.allowed()}{extra}"
        )

    kind = spec.kind
    if kind is bool:
        if isinstance(value, bool):
            v: Any = value
        elif isinstance(value, str) and value.lower() in ("true", "false"):
            v = value.lower() == "true"
        else:
            raise bad()
    elif kind is int:
        if isinstance(value, bool) or not isinstance(value, int):
            if isinstance(value, float) and value.is_integer():
                value = int(value)
            else:
                raise bad()
        v = int(value)
    elif kind is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise bad()
        v = float(value)
        if not math.isfinite(v):
            raise bad()
    elif kind is str:
        if spec.numbers_as_str and isinstance(value, (int, float)) and not isinstance(value, bool):
            value = repr(value)
        if not isinstance(value, str):
            raise bad()
        v = value
    else:  # pragma: no cover - only the kinds above are used
        raise bad()
    if spec.choices is not None and v not in spec.choices:
        raise bad()
    if spec.lo is not None and (v < spec.lo or (spec.lo_open and v == spec.lo)):
        raise bad()
    if spec.hi is not None and v > spec.hi:
        raise bad()
    return v


def _build(cls: type, data: Mapping[str, Any], prefix: str) -> Any:
    hints = _section_types(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    for name in data:
        if name not in fields:
            known = ", ".join(sorted(fields))
            where = f"section {prefix.rstrip('.')!r}" if prefix else "the top level"
            raise ConfigError(f"unknown configuration key {prefix + name!r}; {where} has: {known}")
    kwargs: dict[str, Any] = {}
    for name, f in fields.items():
        tp = hints[name]
        key = prefix + name
        if _is_section(tp):
            sub = data.get(name, {})
            if not isinstance(sub, Mapping):
                raise ConfigError(f"configuration key {key!r} is a section; got the value {sub!r}")
            kwargs[name] = _build(tp, sub, key + ".")
        elif name in data:
            kwargs[name] = _coerce(key, data[name], f.metadata["spec"])
    obj = cls(**kwargs)
    _cross_check(obj, prefix)
    return obj


def _cross_check(obj: Any, prefix: str) -> None:
    if isinstance(obj, (DlibEmbedderConfig, ArcfaceOnnxEmbedderConfig)):
        if obj.tau_off > obj.tau_on:
            raise ConfigError(
                f"invalid thresholds for {prefix.rstrip('.')!r}: tau_off {obj.tau_off} > tau_on "
                f"{obj.tau_on}; expected tau_off <= tau_on (a Schmitt trigger needs a gap)"
            )
    if isinstance(obj, GestureConfig):
        g = obj.svm_gamma
        if g not in ("scale", "auto"):
            try:
                ok = float(g) > 0
            except ValueError:
                ok = False
            if not ok:
                raise ConfigError(
                    f"invalid configuration value for {prefix + 'svm_gamma'!r}: {g!r}; "
                    "expected 'scale', 'auto' or a positive number"
                )
    if isinstance(obj, PerceptionConfig) and obj.faces_phase >= obj.faces_every_n:
        raise ConfigError(
            f"invalid configuration value for {prefix + 'faces_phase'!r}: {obj.faces_phase}; expected "
            f"0..{obj.faces_every_n - 1} (below perception.faces_every_n)"
        )
    if isinstance(obj, IdentityConfig):
        sub = getattr(obj, obj.embedder, None)
        if sub is None or not hasattr(sub, "tau_on") or not hasattr(sub, "tau_off"):
            raise ConfigError(
                f"embedder {obj.embedder!r} has no thresholds of its own in identity.{obj.embedder}; "
                "every embedder needs its own tau_on/tau_off"
            )
    if isinstance(obj, NarratorConfig):
        b = obj.backend
        if not (b in ("template", "embedded") or b.startswith("gguf:") or b.startswith("openai:")):
            raise ConfigError(
                f"invalid configuration value for {prefix + 'backend'!r}: {b!r}; expected "
                "'template', 'embedded', 'gguf:PATH' or 'openai:URL'"
            )
    if isinstance(obj, BindingConfig):
        if obj.palm_face_ratio_min >= obj.palm_face_ratio_max:
            raise ConfigError(
                f"invalid configuration value for {prefix + 'palm_face_ratio_min'!r}: {obj.palm_face_ratio_min}; "
                f"expected below {prefix + 'palm_face_ratio_max'} ({obj.palm_face_ratio_max})"
            )
        if obj.pose_wrist_match_fw >= obj.pose_wrist_reject_fw:
            raise ConfigError(
                f"invalid configuration value for {prefix + 'pose_wrist_match_fw'!r}: {obj.pose_wrist_match_fw}; "
                f"expected below {prefix + 'pose_wrist_reject_fw'} ({obj.pose_wrist_reject_fw})"
            )


def parse_override(text: str) -> tuple[list[str], Any]:
    """``section.key=value`` → (path, value).  Values are TOML scalars, else bare strings."""
    if "=" not in text:
        raise ConfigError(f"invalid --set {text!r}; expected section.key=value")
    key, raw = text.split("=", 1)
    key = key.strip()
    if not key or any(not p for p in key.split(".")):
        raise ConfigError(f"invalid --set {text!r}; expected section.key=value")
    raw = raw.strip()
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw
    return key.split("."), value


def _merge(dst: dict[str, Any], path: Sequence[str], value: Any) -> None:
    node = dst
    for p in path[:-1]:
        nxt = node.setdefault(p, {})
        if not isinstance(nxt, dict):
            raise ConfigError(f"configuration key {'.'.join(path)!r}: {p!r} is not a section")
        node = nxt
    node[path[-1]] = value


def load_config(
    path: str | Path | None = None,
    overrides: Sequence[str] = (),
    *,
    base: Mapping[str, Any] | None = None,
) -> Config:
    """Resolve defaults ← ``base`` dict ← TOML file ← ``--set`` overrides, validated."""
    data: dict[str, Any] = {}
    if base:
        _deep_update(data, base)
    if path is not None:
        p = Path(path)
        try:
            raw = p.read_bytes()
        except OSError as e:
            raise ConfigError(f"cannot read configuration file {str(p)!r}: {e.strerror}") from None
        try:
            _deep_update(data, tomllib.loads(raw.decode("utf-8")))
        except (tomllib.TOMLDecodeError, UnicodeDecodeError) as e:
            raise ConfigError(f"configuration file {str(p)!r} is not valid TOML: {e}") from None
    for text in overrides:
        keys, value = parse_override(text)
        _merge(data, keys, value)
    return _build(Config, data, "")


def _deep_update(dst: dict[str, Any], src: Mapping[str, Any]) -> None:
    for k, v in src.items():
        if isinstance(v, Mapping) and isinstance(dst.get(k), dict):
            _deep_update(dst[k], v)
        elif isinstance(v, Mapping):
            dst[k] = {}
            _deep_update(dst[k], v)
        else:
            dst[k] = v


def iter_specs(cls: type = Config, prefix: str = "") -> list[tuple[str, Spec, Any]]:
    """All (dotted key, spec, default) triples, for docs and ``config show``."""
    out: list[tuple[str, Spec, Any]] = []
    hints = _section_types(cls)
    default = cls()
    for f in dataclasses.fields(cls):
        tp = hints[f.name]
        if _is_section(tp):
            out.extend(iter_specs(tp, prefix + f.name + "."))
        else:
            out.append((prefix + f.name, f.metadata["spec"], getattr(default, f.name)))
    return out


def to_toml(cfg: Config) -> str:
    """Render a resolved configuration as TOML (``igate config show``)."""

    def scalar(v: Any) -> str:
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, str):
            return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
        return repr(v)

    lines: list[str] = []

    def emit(d: Mapping[str, Any], name: str) -> None:
        flat = {k: v for k, v in d.items() if not isinstance(v, Mapping)}
        subs = {k: v for k, v in d.items() if isinstance(v, Mapping)}
        if name:
            lines.append(f"[{name}]")
        for k, v in flat.items():
            lines.append(f"{k} = {scalar(v)}")
        if name:
            lines.append("")
        for k, v in subs.items():
            emit(v, f"{name}.{k}" if name else k)

    emit(cfg.to_dict(), "")
    return "\n".join(lines).rstrip() + "\n"
