"""``igate fly``: assemble the system, validate before arming, enrol, fly, land.

Start-up order (nothing arms until every step has passed):

1. resolve the configuration; load and self-test the gesture classifier (an SVM
   artifact is hash-checked and must predict on a canonical hand) — any failure
   refuses takeoff with the reason;
2. create the run directory and write the manifest (config, classifier and
   embedder hashes, preregistration hash) — before arming;
3. connect the link (or start the emulator), start telemetry and video;
4. start the embedder process; enrol the operator (N accepted face crops);
5. take off (unless ``--no-takeoff`` or ``--drone none``) and run the loop.

Ctrl-C and SIGTERM land in every phase after the run directory exists (connect,
enrolment, the whole takeoff, flight): ``land`` is retried until acknowledged or the
telemetry shows the ground (:mod:`igate.drone.landing`, bounded by
``link.land_retry_bound_s``), then everything is closed with bounded joins; exit
status 0 once landed, 3 if no landing could be confirmed.  The template lives only inside the identity step.

Operator interface: the overlay window (:mod:`igate.runtime.overlay_window`; not
with ``--headless``) and its keys (:mod:`igate.runtime.keys`: land, emergency, quit,
failsafe re-arm, take off).  ``--record-video`` keeps the raw H.264 with its index
(:mod:`igate.runtime.recorder`) for ``igate replay``; ``--protocol cued-holds`` and
``--trials FILE`` run trial protocols (:mod:`igate.runtime.protocols`).  Telemetry
is logged per packet from the listener thread (``TelloLink.state_tap``).
"""

from __future__ import annotations

import contextlib
import logging
import sys
import threading
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterator

from igate.clock import SYSTEM_CLOCK, Clock, ManualClock
from igate.config import Config
from igate.errors import UserError

from igate.runlog.writer import RunLogError

log = logging.getLogger(__name__)


class FlyError(UserError):
    """A start-up check failed: the aircraft is not armed."""


class LandingUnconfirmed(UserError):
    """The shutdown could not confirm a landing within ``link.land_retry_bound_s``."""

    exit_code = 3


@dataclass
class FlyOptions:
    drone: str = "tello"  # tello | emulator | none
    camera: str = "drone"  # drone | webcam[:N] | FILE
    classifier: str | None = None  # overrides gesture.classifier
    model_path: str | None = None
    model_sha256: str | None = None
    no_takeoff: bool = False
    hover_lock: bool = False
    headless: bool = False
    realtime: bool = False
    record_video: bool = False
    prereg: str | None = None
    enrol_from: str | None = None  # a video file to enrol from (default: the camera)
    max_duration_s: float | None = None
    protocol: str | None = None  # None | "cued-holds"
    trials: str | None = None  # a YAML trial script
    rearm_step_pct: float = 1.0  # the re-arm key lowers the battery threshold by this
    holds_rounds: int = 6  # cued holds: rounds of every class once (6 x 7 = 42 holds)
    drone_ip: str | None = None
    local_ip: str | None = None
    emulator: Any = None  # an already running emulator (demo/tests); the caller stops it
    # --drone emulator from the CLI: called with the host's clock, returns a started
    # emulator that run_fly stops at the end (runtime imports neither igate.emulator nor igate.demo).
    emulator_factory: Callable[[Clock], Any] | None = None
    # The clock the host runs on when not deterministic; the demo passes the
    # ScaledClock it shares with its emulator (``igate demo --speed``).
    clock: Clock | None = None
    command_line: list[str] = field(default_factory=lambda: list(sys.argv))
    # issue 19: the flight as a Rerun recording (biometric data: faces, scores; opt-in by name)
    rerun_path: str | None = None  # --rerun PATH.rrd
    view: bool = False  # --view: serve it to Rerun's web viewer
    view_host: str = "127.0.0.1"  # --view-host: another address only when named
    view_port: int = 9090  # --view-port: the web viewer; its gRPC server listens on port + 1


def _parse_camera(camera: str) -> tuple[str, Any]:
    if camera == "drone":
        return "drone", None
    if camera == "webcam" or camera.startswith("webcam:"):
        idx = camera.split(":", 1)[1] if ":" in camera else "0"
        if not idx.isdigit():
            raise FlyError(f"--camera {camera!r}: expected webcam or webcam:N with N a camera index")
        return "webcam", int(idx)
    p = Path(camera)
    if not p.is_file():
        raise FlyError(f"--camera {camera!r}: expected 'drone', 'webcam[:N]' or an existing video file")
    return "file", p


# ---------------------------------------------------------------------------- classifier


def build_classifier(cfg: Config, *, name: str, model_path: str | None, model_sha256: str | None):
    """Load and self-test the classifier; returns (classifier, manifest info)."""

    from igate.gesture.labels import GESTURES
    from igate.perception.types import HandReading

    if name == "rule":
        from igate.gesture.rule import RuleClassifier

        clf = RuleClassifier.from_config(cfg.gesture)
        info = {"name": "rule", "model_path": None, "model_sha256": None, "feature_variant": "image"}
    elif name == "svm":
        from igate.gesture.artifact import ArtifactError
        from igate.gesture.svm import SvmClassifier, SvmError

        path = model_path or cfg.gesture.model_path
        if not path:
            raise FlyError("--classifier svm needs --model PATH (an SVM artifact written by 'igate train')")
        try:
            clf = SvmClassifier.from_artifact(str(path), expected_sha256=model_sha256 or cfg.gesture.model_sha256 or None)
        except (ArtifactError, SvmError) as e:
            raise FlyError(f"refusing to arm: {e}") from None
        from igate.runlog.manifest import sha256_file

        info = {"name": "svm", "model_path": str(path), "model_sha256": sha256_file(path),
                "feature_variant": clf.feature_variant}
    else:
        raise FlyError(f"--classifier {name!r}: expected 'rule' or 'svm'")
    # Self-test: a canonical open hand must produce one of the vocabulary's labels.
    lm = _canonical_hand()
    reading = HandReading(landmarks_norm=lm, handedness="Right", score=1.0,
                          box_norm=(float(lm[:, 0].min()), float(lm[:, 1].min()),
                                    float(lm[:, 0].max()), float(lm[:, 1].max())),
                          seq=0, t_rx=0.0)
    try:
        pred = clf.update(reading, t_s=0.0)
        clf.reset()
    except Exception as e:
        raise FlyError(f"refusing to arm: the {name} classifier failed its self-test prediction: {e}") from None
    if pred.label not in (*GESTURES, "OTHER"):  # issue 17: OTHER (entering the pose) is a valid answer
        raise FlyError(f"refusing to arm: the {name} classifier's self-test returned {pred.label!r}")
    return clf, info


def _canonical_hand():
    """A plausible right hand (index pointing up) in normalised image coordinates."""
    import numpy as np

    pts = np.array([
        [0.50, 0.80], [0.45, 0.75], [0.42, 0.70], [0.40, 0.66], [0.38, 0.62],
        [0.47, 0.62], [0.47, 0.54], [0.47, 0.49], [0.47, 0.44],
        [0.51, 0.62], [0.52, 0.66], [0.52, 0.69], [0.52, 0.71],
        [0.55, 0.63], [0.55, 0.67], [0.55, 0.70], [0.55, 0.72],
        [0.58, 0.65], [0.58, 0.68], [0.58, 0.70], [0.58, 0.72],
    ])
    return np.column_stack([pts, np.zeros(21)])


# ---------------------------------------------------------------------------- frames


def iter_frames(source: Any, *, limit_s: float | None = None, clock: Clock) -> Iterator[Any]:
    """Frames of a source, newest each time, until it is exhausted (for enrolment)."""
    last = None
    t0 = clock.now()
    while not source.exhausted:
        if limit_s is not None and clock.now() - t0 > limit_s:
            return
        r = source.get(newer_than_seq=last, timeout_s=0.1)
        if r is None:
            continue
        last = r.frame.seq
        yield r.frame


# ---------------------------------------------------------------------------- the command


class _InterruptsLand:
    """While a session runs, SIGINT and SIGTERM both raise KeyboardInterrupt in the main
    thread, so the loop stops and the shutdown path lands the aircraft.

    SIGTERM's default action would kill the process with the aircraft airborne (it would
    hover until the Tello's 15 s auto-land); an inherited SIG_IGN for SIGINT (a process
    started in the background by a non-interactive shell) would make Ctrl-C do nothing.
    Only the main thread can install handlers; elsewhere this is a no-op.
    """

    def __enter__(self) -> "_InterruptsLand":
        import signal

        self._old: dict[int, Any] = {}
        self.fired = 0
        if threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGINT, signal.SIGTERM):
                self._old[sig] = signal.signal(sig, self._raise)
        return self

    def _raise(self, signum: int, frame: Any) -> None:
        # Only the first signal interrupts: a second Ctrl-C must not abort the landing
        # the first one started (that landing is bounded by link.land_retry_bound_s).
        self.fired += 1
        if self.fired == 1:
            raise KeyboardInterrupt(f"signal {signum}")
        log.warning("signal %d again: still landing (bounded by link.land_retry_bound_s)", signum)

    def shield(self) -> None:
        """The shutdown has begun: later signals are logged, never raised."""
        self.fired = max(self.fired, 1)

    def __exit__(self, *exc: object) -> None:
        import signal

        for sig, old in self._old.items():
            signal.signal(sig, old)


def run_fly(cfg: Config, opts: FlyOptions, *, progress: Callable[[str], None] | None = None,
            session_hook: Callable[[Any], None] | None = None) -> Path:
    """Run a whole session; returns the run directory.  Raises FlyError before arming.

    SIGINT (Ctrl-C) and SIGTERM land the aircraft (see :class:`_InterruptsLand`).
    """
    with _InterruptsLand() as guard:
        return _run_fly(cfg, opts, progress=progress, session_hook=session_hook, guard=guard)


@dataclass
class Preflight:
    """The arming checks' outcome: everything validated before anything starts."""

    kind: str  # drone | webcam | file
    cam: Any
    deterministic: bool
    clock: Clock
    script: Any
    classifier: Any
    classifier_name: str
    clf_info: dict[str, Any]
    prereg_sha: str | None
    spec: Any
    emb_info: dict[str, Any]
    recording: dict[str, Any] | None


def preflight(cfg: Config, opts: FlyOptions) -> Preflight:
    """The arming checks, separate from the assembly: options, display, trial script,
    classifier self-test, preregistration and model hashes.  Raises FlyError; starts nothing."""
    from igate.identity.embedder import EmbedderSpec
    from igate.runlog.manifest import sha256_file

    kind, cam = _parse_camera(opts.camera)
    if opts.drone not in ("tello", "emulator", "none"):
        raise FlyError(f"--drone {opts.drone!r}: expected tello, emulator or none")
    if kind == "drone" and opts.drone == "none":
        raise FlyError("--camera drone needs a drone: use --drone tello|emulator, or --camera webcam/FILE")
    deterministic = kind == "file" and not opts.realtime and opts.drone == "none"
    clock: Clock = ManualClock(start_s=0.0) if deterministic else (opts.clock or SYSTEM_CLOCK)
    if opts.protocol not in (None, "cued-holds"):
        raise FlyError(f"--protocol {opts.protocol!r}: expected 'cued-holds' (other trial scripts: --trials FILE)")
    if opts.protocol == "cued-holds" and opts.drone != "none" and not opts.hover_lock:
        raise FlyError("--protocol cued-holds in flight needs --hover-lock: a sustained directional command "
                       "translates ~3.9 m in 6 s, so the paper held the transmitted RC at zero")
    if not opts.headless:
        from igate.runtime.overlay_window import check_display

        check_display()  # before anything starts: no display must be a clear error, never an abort
    if opts.record_video and kind == "webcam":
        raise FlyError("--record-video keeps the drone's raw H.264 (or references a video file); "
                       "a webcam has no H.264 stream to keep")
    if not opts.rearm_step_pct > 0:
        raise FlyError(f"--rearm-step {opts.rearm_step_pct!r}: expected a positive percentage")
    script = None
    if opts.trials:
        from igate.runtime.protocols import load_trial_script

        script = load_trial_script(opts.trials)
    if opts.drone == "emulator" and opts.emulator is None and opts.emulator_factory is None:
        raise FlyError("--drone emulator: no emulator was given (igate fly's CLI starts one)")
    name = opts.classifier or cfg.gesture.classifier
    classifier, clf_info = build_classifier(cfg, name=name, model_path=opts.model_path,
                                            model_sha256=opts.model_sha256)
    prereg_sha = None
    if opts.prereg:
        try:
            prereg_sha = sha256_file(opts.prereg)
        except OSError as e:
            raise FlyError(f"--prereg {opts.prereg!r}: cannot read ({e.strerror})") from None
    spec = EmbedderSpec.from_config(cfg.identity).resolved()  # dlib: the ONNX build (or the dlib fallback)
    emb_info = spec.manifest_info()
    if kind == "file":  # a video that cannot be decoded: one line, before a run directory exists
        from igate.camera.file import check_video_file

        for v in {cam, opts.enrol_from or cam}:
            check_video_file(v)
    recording: dict[str, Any] | None = None
    if opts.record_video:
        from igate.runtime.recorder import VIDEO_FILE, file_recording_info

        recording = (file_recording_info(cam) if kind == "file"
                     else {"kind": "drone", "file": VIDEO_FILE, "index": "video_index.csv"})
    return Preflight(kind=kind, cam=cam, deterministic=deterministic, clock=clock, script=script,
                     classifier=classifier, classifier_name=name, clf_info=clf_info, prereg_sha=prereg_sha,
                     spec=spec, emb_info=emb_info, recording=recording)


def flown_config(cfg: Config, opts: FlyOptions, clf_info: dict[str, Any]) -> Config:
    """``cfg`` with ``--classifier`` / ``--model`` / ``--model-sha256`` applied, so that the
    manifest's config records the classifier actually flown (``igate check`` compares
    ``config.gesture.classifier`` with ``manifest.classifier.name``: before session 6,
    ``igate fly --classifier svm`` wrote ``rule`` there and failed its own check).  The
    sha256 pin stays the user's (``--model-sha256``, else the config's), never the model's
    own hash, so check still compares a pin with the model."""
    from dataclasses import replace

    g = cfg.gesture
    g = replace(g, classifier=clf_info["name"],
                model_path=clf_info["model_path"] if clf_info["name"] == "svm" else g.model_path,
                model_sha256=opts.model_sha256 or g.model_sha256)
    return replace(cfg, gesture=g)


@dataclass
class _Parts:
    """What the assembly built so far (the shutdown callbacks read it)."""

    link: Any = None
    emulator: Any = None
    worker: Any = None
    session: Any = None
    interrupted: bool = False
    landing: Any = None
    landed: bool = False


def _closing(stack: contextlib.ExitStack, what: str, fn: Callable[[], Any]) -> None:
    """Register ``fn`` on the stack; on the way out it may fail but never stops the rest."""

    def close() -> None:
        try:
            fn()
        except Exception as e:  # never hang or crash on the way out
            log.warning("shutdown: %s failed: %s", what, e)

    stack.callback(close)


def _run_fly(cfg: Config, opts: FlyOptions, *, progress: Callable[[str], None] | None = None,
             session_hook: Callable[[Any], None] | None = None, guard: "_InterruptsLand | None" = None) -> Path:
    """Arming checks, then the assembly: every component is registered on an ExitStack
    as it is built, so shutdown runs in reverse order of construction (session and
    landing first, the run directory last)."""
    from igate.drone.rc import RcSender
    from igate.identity.enrol import enrol_from_config
    from igate.identity.gate import SchmittGate
    from igate.identity.live import IdentityStep
    from igate.identity.worker import EmbedderWorker
    from igate.perception.faces import FaceDetector
    from igate.runlog.manifest import build_manifest
    from igate.runlog.writer import RunWriter
    from igate.runtime.session import CommandLogger, FlightSession, TelemetryLogger

    say = progress or (lambda msg: log.info(msg))
    pf = preflight(cfg, opts)
    cfg = flown_config(cfg, opts, pf.clf_info)  # the manifest's config names the classifier that flies
    kind, cam, clock, deterministic = pf.kind, pf.cam, pf.clock, pf.deterministic
    parts = _Parts()
    holds = None
    with contextlib.ExitStack() as stack:
        # 2. run directory + manifest, before arming (closed last, after the summary)
        run = RunWriter.create(cfg.run.runs_dir)
        stack.callback(run.close)
        _closing(stack, "summary", lambda: run.write_summary(_summary(clock, parts)))
        try:
            run.write_manifest(build_manifest(
                config=cfg.to_dict(), command_line=opts.command_line,
                seeds={"run": cfg.run.seed, "split": cfg.gesture.split_seed},
                classifier=pf.clf_info, embedder=pf.emb_info, prereg_sha256=pf.prereg_sha,
                biometric_video=opts.record_video,
                biometric_recording=("served" if opts.view else None) if opts.rerun_path is None else opts.rerun_path,
                extra={"fly": {"drone": opts.drone, "camera": opts.camera, "hover_lock": opts.hover_lock,
                               "no_takeoff": opts.no_takeoff, "deterministic_clock": deterministic,
                               # seconds of run time per real second (1.0 unless `igate demo --speed`)
                               "time_scale": float(getattr(clock, "speed", 1.0)),
                               "protocol": opts.protocol, "trials": opts.trials},
                       "recording": pf.recording},
            ))
            say(f"run directory {run.path}")

            # 3. link / source
            telemetry = TelemetryLogger(run)
            recorder = None
            if pf.recording is not None and pf.recording["kind"] == "drone":
                from igate.runtime.recorder import VideoRecorder

                recorder = VideoRecorder(run)
                _closing(stack, "video recorder", recorder.close)
            viewer = _viewer_sink(cfg, opts, run, say)
            if viewer is not None:
                _closing(stack, "rerun recording", viewer.close)
                run.observers.append(viewer.write)
                if kind == "file":
                    viewer.video_file(str(cam))
            video_tap = _chain_taps(recorder, viewer.access_unit if viewer is not None else None)
            if opts.drone in ("tello", "emulator"):
                factory = opts.emulator_factory
                if opts.drone == "emulator" and opts.emulator is None and factory is not None:
                    parts.emulator = factory(clock)
                    _closing(stack, "emulator", parts.emulator.stop)
                emu = opts.emulator or parts.emulator
                parts.link = _connect(cfg, opts, clock=clock, say=say, emulator=emu, state_tap=telemetry,
                                      video_tap=video_tap, command_tap=CommandLogger(run))
                _closing(stack, "link", parts.link.close)
                # Land before the link closes, in every phase from here on (issue 18.1).
                stack.callback(_land_at_shutdown, run, parts, cfg, clock)
            link = parts.link
            if kind == "drone":
                from igate.drone.source import DroneFrameSource

                source: Any = DroneFrameSource(link)
            elif kind == "webcam":
                from igate.camera.webcam import WebcamSource

                source = WebcamSource(cam, clock=clock)
            else:
                from igate.camera.file import VideoFileSource

                source = VideoFileSource(cam, clock=clock, realtime=opts.realtime)
            if kind != "file":
                source.start()
            _closing(stack, "frame source", source.stop)

            # 4. embedder process and enrolment
            say("starting the embedder process")
            parts.worker = worker = EmbedderWorker.from_config(cfg.identity, clock=clock, size_jobs=not deterministic)
            _closing(stack, "embedder", worker.close)

            def _embedder_event(kind: str, detail: str) -> None:
                # issue 18 item 3: a dead / restarted / lost embedder is an event and a console line, never silent
                _best_effort_write(run, "events", {"t": clock.now(), "kind": kind, "detail": detail})
                say(f"identity: {kind}: {detail}")

            worker.on_event = _embedder_event
            worker.start(wait=True)
            say(f"enrolling the operator ({cfg.identity.enrol_n} face crops)")
            face_detector = FaceDetector.from_config(cfg.perception)
            embedder = pf.spec.build()
            if kind == "file":
                from igate.camera.file import VideoFileSource

                enrol_clock = ManualClock(start_s=0.0)
                with VideoFileSource(opts.enrol_from or cam, clock=enrol_clock) as enrol_src:
                    frames = iter_frames(enrol_src, clock=enrol_clock)
                    template = enrol_from_config(frames, face_detector, embedder, cfg.identity, clock=enrol_clock)
            else:
                frames = iter_frames(source, clock=clock, limit_s=cfg.identity.enrol_timeout_s)
                template = enrol_from_config(frames, face_detector, embedder, cfg.identity, clock=clock)
            face_detector.close()
            del embedder
            run.write("events", {"t": clock.now(), "kind": "enrolled", "detail": f"{cfg.identity.enrol_n} crops"})
            say("operator enrolled (template in memory only)")
            if kind == "file":
                source.start()

            identity = IdentityStep(worker, template, SchmittGate.from_config(cfg.identity), clock=clock, sync=deterministic)
            perception = build_perception(cfg)
            _closing(stack, "perception", perception.close)
            narrator = _narrator(cfg, run, clock)
            if narrator is not None:
                _closing(stack, "narrator", narrator.close)

            rc = link.rc if link is not None else RcSender.from_config(cfg, lambda text: None, clock=clock)
            if opts.hover_lock:
                # Hover lock sits at the transmit boundary only: zeros go on the wire,
                # the logged command is what the arbiter computed.
                rc.suppress_transmit(True)
            from igate.runtime.overlay_window import OverlayModel, OverlayWindow

            view = OverlayModel(hover_lock=opts.hover_lock)
            window = None
            if not opts.headless:
                window = OverlayWindow()  # no display: a clear error before arming
                _closing(stack, "overlay window", window.close)
            protocols: list[Any] = []
            if opts.protocol == "cued-holds":
                from igate.gesture.labels import GESTURES
                from igate.runtime.protocols import HOLDS_FILE, CuedHoldProtocol

                holds = CuedHoldProtocol(seed=cfg.run.seed, classes=_vocabulary(pf.classifier, GESTURES),
                                         rounds=opts.holds_rounds, say=say)
                _closing(stack, "hold records", lambda: holds.write_holds_csv(run.path / HOLDS_FILE))
                protocols.append(holds)
            if pf.script is not None:
                from igate.runtime.protocols import ScriptedTrials

                protocols.append(ScriptedTrials(pf.script))
            ui = _OperatorUi(view=view, window=window, protocols=protocols, holds=holds,
                             rearm_step_pct=opts.rearm_step_pct, viewer=viewer)
            parts.session = session = FlightSession(
                cfg, clock=clock, source=source, perception=perception, classifier=pf.classifier,
                classifier_name=pf.classifier_name, run=run, identity=identity, rc=rc, drive_rc=link is None,
                link=link, narrator=narrator, expect_telemetry=link is not None,
                telemetry_logger=telemetry if link is not None else None,
                on_frame=ui.on_frame, on_step=ui.on_step,
                body_evidence=None if deterministic else _body_evidence_worker(cfg),
            )
            rc.on_record = session.on_rc_record  # one commands row per transmission
            _closing(stack, "pose", session.step.close)  # MediaPipe Pose of binding (issue 16) and its worker
            if link is not None:  # issue 18 item 2: the sender went silent for a hung pipeline / resumed
                rc.on_heartbeat = lambda silent, t: _best_effort_write(run, "events", {
                    "t": t, "kind": "rc_heartbeat_lost" if silent else "rc_heartbeat_back",
                    "detail": "no setpoint from the pipeline: rc stopped, the Tello auto-lands 15 s later"
                              if silent else "setpoints again: rc resumed"})
            if link is not None:
                # The landing again, now first of all (after the operator's actions finish):
                # the first registration above then finds it done.
                stack.callback(_land_at_shutdown, run, parts, cfg, clock)
            _closing(stack, "operator action", lambda: session.action_done(timeout_s=25.0))
            if session_hook is not None:
                session_hook(session)

            # 5. arm
            if link is not None and not opts.no_takeoff:
                say("taking off")
                run.write("events", {"t": clock.now(), "kind": "takeoff", "detail": ""})
                link.takeoff()
            say("flying: Ctrl-C lands" + ("" if opts.headless else "; " + _keys_help()))
            for p in protocols:
                p.start(run, session.t_start)
            session.run_loop(max_duration_s=opts.max_duration_s,
                             until=(lambda: holds.done(clock.now())) if holds is not None else None)
        except RunLogError as e:  # the record cannot be written (a full disk): land, say so once
            say(f"cannot write the run record: landing ({e})")
            _best_effort_write(run, "events", {"t": clock.now(), "kind": "error", "detail": f"run record: {e}"})
            raise
        except KeyboardInterrupt:
            # Any phase after the run directory exists: connecting, enrolling, inside
            # link.takeoff() (its ~2.7 s), flying.  The stack's landing below lands.
            parts.interrupted = True
            say("interrupted (Ctrl-C / SIGTERM): landing")
            _best_effort_write(run, "events", {"t": clock.now(), "kind": "interrupt", "detail": "SIGINT or SIGTERM"})
        finally:
            if guard is not None:
                guard.shield()  # from here on a signal cannot abort the landing
    landing = parts.landing
    if landing is not None and not landing.landed:
        raise LandingUnconfirmed(f"landing not confirmed: {landing.detail or landing.outcome} "
                                 f"({landing.attempts} land attempts); see {run.path}/events.csv")
    return run.path


def _viewer_sink(cfg: Config, opts: FlyOptions, run: Any, say: Callable[[str], None]) -> Any:
    """``--rerun PATH`` / ``--view``: the flight's Rerun recording (igate.viewer), or None."""
    if opts.rerun_path is None and not opts.view:
        return None
    from igate.viewer.sink import RerunSink

    say("recording for Rerun: it holds face video and similarity scores (biometric data, kept because you asked)")
    tau_on, tau_off = cfg.identity.thresholds()
    sink = RerunSink(recording_id=run.path.name, tau_on=tau_on, tau_off=tau_off, rrd_path=opts.rerun_path,
                     serve=opts.view, web_port=opts.view_port, grpc_port=opts.view_port + 1,
                     bind_host=opts.view_host)
    if sink.url is not None:
        say(f"live view: {sink.url} (viewing only; no control from the page)")
    return sink


def _chain_taps(*taps: Any) -> Any:
    """One video tap calling each given tap (the recorder, the Rerun sink) in order."""
    live = [t for t in taps if t is not None]
    if not live:
        return None
    if len(live) == 1:
        return live[0]

    def tap(au: Any, seqs: Any, decoder_open: int) -> None:
        for t in live:
            t(au, seqs, decoder_open)

    return tap


def _vocabulary(classifier: Any, default: tuple[str, ...]) -> tuple[str, ...]:
    """The classes a classifier decodes (each is cued on its own vocabulary), else all seven."""
    for obj in (classifier, getattr(classifier, "model", None)):
        c = getattr(obj, "classes", None)
        if c is not None and len(c):
            return tuple(str(x) for x in c)
    return default


def _keys_help() -> str:
    from igate.runtime.keys import HELP_TEXT

    return HELP_TEXT


class _OperatorUi:
    """The session's per-frame and per-step callbacks: overlay, keys, protocols."""

    def __init__(self, *, view: Any, window: Any, protocols: list[Any], holds: Any, rearm_step_pct: float,
                 viewer: Any = None) -> None:
        self.view = view
        self.window = window
        self.protocols = protocols
        self.holds = holds
        self.rearm_step_pct = rearm_step_pct
        self._shown_seq: int | None = None
        self.viewer = viewer

    def on_frame(self, recs: Any) -> None:
        read, pr = recs.read, recs.perception
        self.view.update(read, pr, recs.gate, recs.decision)
        if self.viewer is not None:  # landmarks and boxes for Rerun: one queue put, off the loop
            from igate.viewer.rerun_log import scored_face_labels

            img = read.frame.image_bgr
            faces = pr.face_list if pr.faces.ran else None
            self.viewer.perception(
                seq=read.frame.seq, t_s=read.frame.t_rx, hands=pr.hands.hands if pr.hands.ran else None,
                faces=faces, width_px=int(img.shape[1]), height_px=int(img.shape[0]),
                face_labels=None if faces is None else scored_face_labels(
                    faces, similarity=recs.gate.score, authorized=recs.gate.authorized))
        if self.holds is not None:
            pred = recs.prediction.label if recs.prediction is not None else None
            self.holds.on_frame(seq=read.frame.seq, t_rx=read.frame.t_rx, hands_ran=pr.hands.ran,
                                hand=pr.hand, prediction=pred)

    def on_step(self, session: Any, now: float) -> None:
        from igate.runtime.keys import apply_key

        cue = None
        for p in self.protocols:
            p.on_step(session.run, now)
            cue = cue or p.cue_text(now)
        self.view.cue = cue
        worker = getattr(getattr(session, "identity", None), "worker", None)
        self.view.identity_status = str(getattr(worker, "status", ""))
        if self.window is not None:
            if self.view.seq != self._shown_seq:
                key = self.window.show(self.view)
                self._shown_seq = self.view.seq
            else:
                key = self.window.poll_key()
            apply_key(session, key, rearm_step_pct=self.rearm_step_pct)


def build_perception(cfg: Config):
    from igate.perception.faces import FaceDetector
    from igate.perception.hands import HandDetector
    from igate.perception.pipeline import Perception

    pc = cfg.perception
    return Perception(hands=HandDetector.from_config(pc), faces=FaceDetector.from_config(pc),
                      hands_every_n=pc.hands_every_n, faces_every_n=pc.faces_every_n,
                      faces_phase=pc.faces_phase)


def _LinkSource(link: Any):  # noqa: N802 - the old name (igate enrol --camera drone)
    from igate.drone.source import DroneFrameSource

    src = DroneFrameSource(link)
    src.start()
    return src


def _connect(cfg: Config, opts: FlyOptions, *, clock: Clock, say: Callable[[str], None], emulator: Any = None,
             state_tap: Any = None, video_tap: Any = None, command_tap: Any = None):
    from igate.drone.link import LinkError, TelloLink

    overrides: dict[str, Any] = {}
    if emulator is not None:  # injected by the CLI, the demo or a test: runtime never builds one
        overrides = dict(drone_ip=emulator.ip, local_ip="127.0.0.1",
                         command_port=emulator.command_address[1],
                         state_port=emulator.drone.state_port, video_port=emulator.drone.video_port)
    if opts.drone_ip:
        overrides["drone_ip"] = opts.drone_ip
    if opts.local_ip:
        overrides["local_ip"] = opts.local_ip
    link = TelloLink.from_config(cfg, clock=clock, **overrides)
    link.state_tap = state_tap  # every telemetry packet, from the first one
    link.video_tap = video_tap  # --record-video: every access unit, from streamon
    link.command_tap = command_tap  # every SDK command attempt, from `command` on
    try:
        say(f"connecting to the Tello at {link.drone_ip}")
        link.connect()
        say(f"battery {link.battery_pct()}%")
        link.streamon()
    except BaseException as e:  # a LinkError, or an interrupt while connecting: nothing has taken off
        link.close()
        if isinstance(e, LinkError):
            raise FlyError(f"cannot connect to the drone: {e}") from None
        raise
    return link


def _narrator(cfg: Config, run: Any, clock: Clock):
    try:
        from igate.narrator.worker import Narrator

        return Narrator.from_config(cfg, sink=lambda row: run.write("narrator", row), clock=clock)
    except Exception as e:  # the narrator is optional; the template is the fallback
        log.warning("narrator unavailable: %s", e)
        return None


def _airborne(link: Any) -> bool:
    """From telemetry: height above 10 cm (a landed Tello reports h 0, tof 10)."""
    st = link.state.latest() if link.state is not None else None
    return st is not None and st.state.h > 10


def _best_effort_write(run: Any, table: str, row: dict[str, Any]) -> None:
    """Shutdown bookkeeping must not raise over the error that got us here (e.g. a full disk)."""
    try:
        run.write(table, row)
    except RunLogError as e:
        log.warning("shutdown: %s", e)


def _land_at_shutdown(run: Any, parts: _Parts, cfg: Config, clock: Clock) -> None:
    """Land if the aircraft may be off the ground (once; registered twice on the stack)."""
    from igate.drone.landing import LandingPolicy, land_until_down

    link, session = parts.link, parts.session
    if parts.landed or link is None:
        return
    parts.landed = True
    try:
        if not link.connected:
            return
        if session is not None and not session.landing_done(timeout_s=0.0):
            # A failsafe landing under way finishes first: it retries up to the same bound as
            # ours (link.land_retry_bound_s), plus one command's reply timeout.
            session.landing_done(timeout_s=session.cfg.link.land_retry_bound_s + session.cfg.link.command_timeout_s)
        # A takeoff sent (maybe still in progress: h <= 10 cm for its first second),
        # height in telemetry, or an interrupt: land, retried until down (bounded).
        if parts.interrupted or link.last_motion is not None or _airborne(link):
            watch_first = link.last_motion is None or link.last_motion[0] != "takeoff"
            _best_effort_write(run, "events", {"t": clock.now(), "kind": "land",
                                 "detail": "shutdown: land until down" + (" (interrupt)" if parts.interrupted else "")})
            parts.landing = land_until_down(
                link, policy=LandingPolicy.from_config(cfg.link), clock=clock, watch_first=watch_first,
                event=lambda kind, detail: _best_effort_write(run, "events", {"t": clock.now(), "kind": kind,
                                                                "detail": f"shutdown: {detail}"}))
    except Exception as e:
        log.error("land at shutdown failed: %s", e)
        _best_effort_write(run, "events", {"t": clock.now(), "kind": "error", "detail": f"land at shutdown: {e}"})
    finally:
        if session is not None:
            session.log_link(clock.now())


def _summary(clock: Clock, parts: _Parts) -> dict[str, Any]:
    summary: dict[str, Any] = {"t_end": clock.now()}
    session, link, worker, landing = parts.session, parts.link, parts.worker, parts.landing
    if landing is not None:
        summary["landing"] = {"outcome": landing.outcome, "attempts": landing.attempts,
                              "refusals": landing.refusals, "elapsed_s": landing.elapsed_s}
    if session is not None:
        c = session.counters
        summary.update({"frames": c.frames, "decisions": c.decisions, "rc_sends": c.rc_sends,
                        "ticks_without_frame": c.ticks_without_frame, "telemetry_rows": c.telemetry_rows,
                        "embed_submissions": c.embed_submissions, "embed_results": c.embed_results,
                        "mode_counts": c.mode_counts})
    if link is not None:
        summary.update({"video_reconnects": link.video_reconnects,
                        "link_rehandshakes": link.link_rehandshakes})
        try:  # issue 18: spoofed-port drops, re-latches, heartbeat trips, evidence completions ...
            summary["link"] = link.counters()
        except Exception as e:  # never fail the shutdown on a counter
            log.warning("shutdown: link counters unavailable: %s", e)
    if worker is not None:
        st = worker.stats
        summary["embedder"] = {"submissions": st.submissions, "results": st.results,
                               "faces_stale": st.faces_stale, "faces_beyond_max": st.faces_beyond_max,
                               "pending_replaced": st.pending_replaced, "restarts": worker.restarts,
                               "status": worker.final_status}
    return summary


def _body_evidence_worker(cfg: Config) -> Any:
    """Binding's body evidence off the loop in a live flight (igate.runtime.body_evidence);
    None when Pose is off (no body evidence: no new binding, fail closed)."""
    if not cfg.binding.pose_enabled:
        return None
    from igate.perception.faces import FaceDetector
    from igate.perception.pose import PoseProbe, hidden_face_detector
    from igate.runtime.body_evidence import BodyEvidenceWorker

    return BodyEvidenceWorker(cfg, pose_factory=PoseProbe,
                              face_detector_factory=lambda: FaceDetector.from_config(cfg.perception),
                              hidden_detector_factory=hidden_face_detector)
