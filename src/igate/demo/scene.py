"""The demo's scene and its script: real photographs staged in the emulator.

Cast (all shipped by registry packages or bundled with a licence):

- the **operator**: matplotlib's public-domain ``grace_hopper.jpg``;
- the **bystander**: scikit-image's public-domain ``astronaut.png``;
- a **hand**: the pointing hand cut out of Google's MediaPipe sample
  ``pointing_up.jpg`` (Apache-2.0, ``igate/assets/hands/ATTRIBUTION.md``); the
  script rotates it by 0/90/180/270° to form UP, LEFT, DOWN, RIGHT for the rule.

The script may change only the emulator's scene and battery; everything else is
the system reacting.  It advances through the scenario's steps by time and by the
aircraft's true pose (e.g. the operator stands up once the aircraft is airborne),
and records each step's window as a trial in the run directory, so the audit can
judge each step from the logs.

Geometry (the emulator's calibrated optics: a 0.16 m face box at distance d is
~215/d px wide; the effective focal length is 1344 px, a 39° horizontal field):
the operator faces the take-off point from 1.3 m north.  Before takeoff she
crouches (face 0.15 m above the floor) so the grounded camera can enrol her; once
the aircraft is airborne she stands (face at 0.85 m, the hover camera height).
A gesture places the hand 0.7 m in front of the aircraft, beside the operator's
face, fixed in the world for the gesture's duration, so the aircraft's motion
toward where the finger points is measured against a still scene.
"""

from __future__ import annotations

import math
import threading
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import cv2
import numpy as np

from igate.emulator.camera import Billboard, Scene, face_billboard

ASSETS = Path(__file__).resolve().parent.parent / "assets"

#: Landmark box of the pointing hand in pointing_up.jpg (measured once with MediaPipe
#: Hands, static mode): x0, y0, x1, y1 as fractions of the 419x419 photo.
POINTING_HAND_BOX_FRAC = (0.7104, 0.0667, 0.8210, 0.3106)
#: The cut-out (hand + 25% margin) is 0.20 m tall at life size: wrist to fingertip
#: is ~0.19 m on an adult hand.
HAND_CUTOUT_HEIGHT_M = 0.20
#: Distance of a gesturing hand from the aircraft: 0.7 m gives a ~380 px tall hand,
#: inside the size range where MediaPipe and the rule read it reliably (300-400 px
#: measured on the cut-out) while the 0.94 m face stays in view beside it.
HAND_DISTANCE_M = 0.70

OPERATOR_DISTANCE_M = 1.3
CROUCH_FACE_HEIGHT_M = 0.15
STAND_FACE_HEIGHT_M = 0.85

ROTATIONS = {
    "UP": None,
    "LEFT": cv2.ROTATE_90_COUNTERCLOCKWISE,  # the finger points to the image's left
    "RIGHT": cv2.ROTATE_90_CLOCKWISE,
    "DOWN": cv2.ROTATE_180,
}


def hand_cutout(margin: float = 0.25) -> np.ndarray:
    """The pointing hand from the bundled photo (BGR), without the woman's face."""
    img = cv2.imread(str(ASSETS / "hands" / "pointing_up.jpg"), cv2.IMREAD_COLOR)
    if img is None:
        raise FileNotFoundError(f"bundled hand photo missing: {ASSETS / 'hands' / 'pointing_up.jpg'}")
    h, w = img.shape[:2]
    x0, y0, x1, y1 = POINTING_HAND_BOX_FRAC
    bw, bh = x1 - x0, y1 - y0
    return img[int(max(0, (y0 - margin * bh) * h)):int(min(h, (y1 + margin * bh) * h)),
               int(max(0, (x0 - margin * bw) * w)):int(min(w, (x1 + margin * bw) * w))].copy()


def hand_images() -> dict[str, np.ndarray]:
    base = hand_cutout()
    return {k: (base if r is None else cv2.rotate(base, r)) for k, r in ROTATIONS.items()}


@dataclass
class Step:
    name: str
    t_start: float
    t_end: float | None = None
    cue: str = ""
    expected: str = ""
    kind: str = "flight"


class DemoScript:
    """The scenario as a state machine called before each rendered frame.

    ``emulator`` gives the true pose and the battery setter; ``clock`` is the
    shared monotonic clock (the emulator and the host run in one process; under
    ``igate demo --speed`` a :class:`~igate.clock.ScaledClock`, so the script's
    durations below stay in scenario seconds);
    ``on_step(step)`` is called when a step closes (the demo writes it as a trial);
    ``on_done()`` when the scenario is over.
    """

    def __init__(self, scene: Scene, *, operator: Billboard, bystander: Billboard, hand: Billboard,
                 hands: dict[str, np.ndarray], clock: Any,
                 on_step: Callable[[Step], None] | None = None, on_done: Callable[[], None] | None = None,
                 progress: Callable[[str], None] | None = None, scenario: bool = True) -> None:
        self.scene = scene
        self.scenario = scenario
        self.operator = operator
        self.bystander = bystander
        self.hand = hand
        self.hands = hands
        self.clock = clock
        self.emulator: Any = None
        self.on_step = on_step or (lambda s: None)
        self.on_done = on_done or (lambda: None)
        self.progress = progress or (lambda m: None)
        self.steps: list[Step] = []
        self.phase = "enrol"
        self._t_phase = 0.0
        self._lock = threading.Lock()
        self._queue: list[tuple[float, str, str]] = []  # gesture plan: (duration, gesture|"rest", label)
        self._cur: Step | None = None
        self._t_item = 0.0
        self.done = False
        self.events: list[tuple[float, str]] = []

    # --------------------------------------------------------------- helpers
    def _pose(self):
        p = self.emulator.pose
        return p() if callable(p) else p

    def _open(self, name: str, *, cue: str = "", expected: str = "", kind: str = "flight") -> None:
        self._close()
        self._cur = Step(name, self.clock.now(), cue=cue, expected=expected, kind=kind)

    def _close(self) -> None:
        if self._cur is not None:
            self._cur.t_end = self.clock.now()
            self.steps.append(self._cur)
            self.on_step(self._cur)
            self._cur = None

    def _enter(self, phase: str, msg: str) -> None:
        self.phase = phase
        self._t_phase = self.clock.now()
        self.events.append((self._t_phase, phase))
        self.progress(msg)

    def _set_face_height(self, board: Billboard, z_face: float, z_face_now: float) -> None:
        x, y, z = board.center_m
        board.center_m = (x, y, z + (z_face - z_face_now))

    def _place_hand(self, gesture: str) -> None:
        p = self._pose()
        psi = math.radians(p.yaw_deg)
        fwd = np.array([math.sin(psi), math.cos(psi)])
        right = np.array([math.cos(psi), -math.sin(psi)])
        img = self.hands[gesture]
        if gesture in ("UP", "DOWN"):
            lat, vert = 0.17, 0.0
        else:
            lat, vert = 0.10, -0.12
        xy = np.array([p.x_m, p.y_m]) + fwd * HAND_DISTANCE_M + right * lat
        cam_z = p.z_m + 0.05
        self.hand.image = img
        # The hand's length (wrist to fingertip) is HAND_CUTOUT_HEIGHT_M whichever way it points.
        h_px, w_px = img.shape[:2]
        self.hand.width_m = HAND_CUTOUT_HEIGHT_M * (w_px / h_px if h_px >= w_px else 1.0)
        self.hand.center_m = (float(xy[0]), float(xy[1]), cam_z + vert)
        self.hand.facing_deg = (p.yaw_deg + 180.0) % 360.0
        self.hand.visible = True

    # --------------------------------------------------------------- the script
    def __call__(self, scene: Scene, t_s: float) -> None:
        with self._lock:
            if self.emulator is None or self.done:
                return
            self._step()

    def _step(self) -> None:
        now = self.clock.now()
        age = now - self._t_phase
        p = self._pose()
        airborne = p.z_m > 0.5
        if self.phase == "enrol":
            if airborne:
                self._set_face_height(self.operator, STAND_FACE_HEIGHT_M, CROUCH_FACE_HEIGHT_M)
                self._enter("standing", "step 2: the operator stands; face following to the standoff")
        elif self.phase == "standing":
            # The follow step's window opens once the takeoff has completed (the climb
            # to 0.8 m takes ~1.6 s after the aircraft passes 0.5 m, plus the reply).
            if age >= 2.5:
                self._enter("follow", "  following")
                self._open("follow", cue="standoff", expected="")
        elif self.phase == "follow":
            if not self.scenario:
                return  # `igate fly --drone emulator`: the operator stays; the user flies
            if age >= 15.0:
                self._enter("gestures", "step 3: the operator's gestures (UP, LEFT, RIGHT, DOWN)")
                self._queue = []
                for g in ("UP", "LEFT", "RIGHT", "DOWN"):
                    self._queue.append((2.0, g, f"gesture-{g}"))
                    self._queue.append((4.0, "rest", ""))
                self._next_gesture()
        elif self.phase == "gestures":
            if now - self._t_item >= self._queue[0][0]:
                self._queue.pop(0)
                if self._queue:
                    self._next_gesture()
                else:
                    self.hand.visible = False
                    self._close()
                    self.operator.visible = False
                    self.bystander.visible = True
                    self._enter("bystander", "step 4: the operator leaves; a bystander's face and hand")
                    self._open("bystander", cue="bystander", expected="")
        elif self.phase == "bystander":
            if age >= 3.0 and not self.hand.visible:
                self._place_hand("UP")
            if self.hand.visible and age >= 5.5 and self.hand.image is self.hands["UP"]:
                self._place_hand("LEFT")
            if age >= 8.0:
                self.hand.visible = False
                self.bystander.visible = False
                self._close()
                self._enter("search", "step 5: nobody in view: the search sweep after 10 s")
                self._open("search", cue="nobody", expected="HOVER->SEARCH")
        elif self.phase == "search":
            if age >= 10.0 + 28.0 + 3.0:
                self._close()
                self.emulator.set_battery(15.0)
                self._enter("failsafe", "step 6: the battery reaches 15%: failsafe landing")
        elif self.phase == "failsafe":
            if not airborne and p.z_m < 0.02 and age >= 6.0:
                self._enter("end", "scenario complete")
                self.done = True
                self.on_done()

    def _next_gesture(self) -> None:
        self._t_item = self.clock.now()
        dur, g, label = self._queue[0]
        if g == "rest":
            self.hand.visible = False
            self._close()
        else:
            self._place_hand(g)
            self._open(label, cue=g, expected="*->GESTURE")


def fly_scene(*, clock: Any) -> tuple[Scene, DemoScript]:
    """The world of `igate fly --drone emulator`: the operator crouches so the grounded
    camera can enrol her, stands once the aircraft is airborne, and stays (no scenario)."""
    return build_scene(clock=clock, scenario=False)


def build_scene(*, clock: Any, **kw: Any) -> tuple[Scene, DemoScript]:
    scene = Scene()
    operator = scene.add(face_billboard("grace_hopper", distance_m=OPERATOR_DISTANCE_M,
                                        face_height_m=CROUCH_FACE_HEIGHT_M, name="operator"))
    bystander = scene.add(face_billboard("astronaut", distance_m=OPERATOR_DISTANCE_M,
                                         face_height_m=STAND_FACE_HEIGHT_M, name="bystander"))
    bystander.visible = False
    hands = hand_images()
    hand = scene.add(Billboard(hands["UP"], (0.0, 0.5, 0.8), HAND_CUTOUT_HEIGHT_M * hands["UP"].shape[1] / hands["UP"].shape[0],
                               name="hand", visible=False))
    script = DemoScript(scene, operator=operator, bystander=bystander, hand=hand, hands=hands,
                        clock=clock, **kw)
    scene.script = script
    return scene, script


def start_fly_emulator(clock: Any):
    """`igate fly --drone emulator`: a started loopback emulator staging the fly scene
    (the CLI injects this into run_fly; the caller of run_fly's factory stops it)."""
    from igate.emulator.local import start_local_emulator

    scene, script = fly_scene(clock=clock)
    emu = start_local_emulator(clock=clock, scene=scene)
    script.emulator = emu
    return emu
