"""The demo's scene and its script: real photographs of whole people staged in the emulator.

Cast (all bundled with a licence, ``igate/assets/*/ATTRIBUTION.md``):

- the **operator**: the woman of Google's MediaPipe sample ``pointing_up.jpg``
  (Apache-2.0), cut out whole — face, shoulders, the raised left arm and its hand
  (``igate/assets/people/operator.png``, :mod:`igate.emulator.people`);
- the **bystander**: a HaGRID sample person showing "four" (CC BY-SA 4.0,
  ``igate/assets/people/bystander.png``), also whole;
- a disembodied **hand** (the pointing hand cut out of ``pointing_up.jpg``) is kept,
  hidden, for tests that stage a hand with no face; the demo script no longer uses it.

Every gesture is made by a person's own arm, life size at the depth of her face
(the photo is scaled by its face box, so the hand in it is scaled with it); see
:mod:`igate.emulator.people` for how an arm is posed.  The operator's gestures:

- ``UP``: the photograph as taken (left forearm raised, index finger up);
- ``LEFT``: the forearm rotated 45 deg about the elbow toward her head and the hand a
  further 45 deg about the wrist: she points across her chest to the image's left;
- ``RIGHT``: the LEFT pose mirrored: she points across her chest with her other arm
  (the whole photo is flipped; her mirrored face scores cosine 0.99 against the
  unmirrored one with dlib, so the gate holds);
- ``DOWN``: the forearm tilted 30 deg about the elbow toward her head and the hand
  turned a further 150 deg about the wrist, so the finger points straight down
  beside her face.  A real wrist cannot flex that far: DOWN is a stand-in for the
  downward point a person makes with the forearm across her chest, which at the
  follow standoff (0.94 m: a 0.67 m x 0.50 m field around her face) falls below the
  picture.  The wrist stays at the end of her forearm and the hand keeps her scale
  and depth, which is what binding judges; MediaPipe Pose (on a region around her
  face) puts her wrist 0.53 face widths from the hand's wrist (UP 0.36, LEFT 0.30,
  RIGHT 0.29).  (With the forearm untilted and the hand at 180 deg MediaPipe Hands
  misses the hand on the rendered frame; at 15/165 deg Pose puts the wrist 1.1 face
  widths away.)
- at rest her forearm hangs from the elbow (167 deg), out of the picture.

The script may change only the emulator's scene and battery; everything else is
the system reacting.  It advances through the scenario's steps by time and by the
aircraft's true pose (e.g. the operator stands up once the aircraft is airborne),
and records each step's window as a trial in the run directory, so the audit can
judge each step from the logs.

Geometry (the emulator's calibrated optics: a 0.16 m face box at distance d is
~215/d px wide; the effective focal length is 1344 px, a 39 deg horizontal field):
the operator faces the take-off point from 1.3 m north.  Before takeoff she
crouches (face 0.15 m above the floor) so the grounded camera can enrol her; once
the aircraft is airborne she stands (face at 0.85 m, the hover camera height) and
the aircraft follows to the 0.94 m standoff.  After the gestures she steps back 1 m: DOWN leaves the aircraft ~0.4 m below her
face, outside the 15 deg half vertical field at the standoff, so the gate closes on
her absence; from 1.94 m it sees her again, the gate reopens and the follow closes
in; the next step starts once the aircraft holds the standoff (true pose).
Side by side (step 4) the bystander
walks in 0.6 m behind her and 0.26 m to the image's left, her face 0.12 m higher (a
taller person), placed in the camera's frame where the aircraft holds the operator, so
her picture does not depend on how well the hold converged: her face ~1.54 m from the
camera, and her raised open hand (HaGRID "four", CENTER for the rule) whole near the
picture's left edge (at 0.94 m the field is 0.67 m wide; nearer the operator the two
could not be told apart by Pose, see SIDE_BY_SIDE_OFFSET_M).  She
lowers it before the operator gestures (RIGHT, on the side away from her), so only one
hand is up at a time.  Alone (step 5) she stands where the operator stood.
"""

from __future__ import annotations

import math
import threading
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import cv2
import numpy as np

from igate.emulator.camera import Billboard, Scene
from igate.emulator.people import ArmPose, Person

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

#: The operator's arm per gesture of the script (see the module docstring).
OPERATOR_POSES: dict[str, ArmPose] = {
    "rest": ArmPose(elbow_deg=167.0),
    "UP": ArmPose(),
    "LEFT": ArmPose(elbow_deg=45.0, wrist_deg=45.0),
    "RIGHT": ArmPose(elbow_deg=45.0, wrist_deg=45.0, mirror=True),
    "DOWN": ArmPose(elbow_deg=30.0, wrist_deg=150.0),
}
#: The bystander (photographed raising her left hand; staged mirrored, so she raises
#: her right, on the image's left, the side away from the operator): the forearm
#: tilted 40 deg toward her head and the hand turned back 20 deg of it (fingers 20 deg
#: toward her head), so that her whole hand stays inside the 39 deg field; at rest it
#: hangs.  (Session 8: turned back the full 40 deg, upright, at the old 0.15 m behind the
#: operator, her little finger sat at the picture's edge, landmark x -23 px; one demo in
#: seven read that hand OTHER, its edge finger folded.)
BYSTANDER_POSES: dict[str, ArmPose] = {
    "rest": ArmPose(elbow_deg=167.0, mirror=True),
    "UP": ArmPose(elbow_deg=40.0, wrist_deg=-20.0, mirror=True),
}
#: Side by side: the bystander's face relative to where the operator's face is when the
#: aircraft holds her (m, in the aircraft camera's frame: right, forward, up; see
#: :meth:`DemoScript._start_side`): 0.26 m to the image's left, 0.60 m further away
#: (1.54 m from the camera: her face ~139 px wide, ~230 px left of the operator's, her raised
#: hand's leftmost landmark ~88 px inside the picture), 0.12 m taller.  Session 8 measured
#: the staging on rendered frames through an H.264 round trip, with the aircraft off its
#: hold as the demo's regain and the follow's deadband allow (standoff 0.86-1.02 m, yaw
#: +-1.2 deg), with ``igate.binding`` as shipped: at 0.15 m behind her (faces ~1 fw apart,
#: the bystander right behind the operator's shoulder) the operator's own RIGHT gesture was
#: bound on 8-13 of 18 frames (pose_ambiguous: the bystander's hanging wrist guessed inside
#: the picture at visibility 0.4-0.5, 2 fw from the operator's hand) and, at 1.2 deg off,
#: the bystander's raised hand was bound to the *operator* on 2-3 of 18 (it lay in the
#: operator's Pose cell; binding.rivals_block_outside_cell).  Here: the operator bound on
#: 18 of 18, the bystander's hand on none, read CENTER on 14 of 15 readings.
SIDE_BY_SIDE_OFFSET_M = (-0.26, 0.60, 0.12)
#: After the gestures the operator steps back this far so the aircraft (low after
#: DOWN) sees her again; the side-by-side step starts once it holds the standoff within
#: these tolerances for 1 s (true pose), or after REGAIN_MAX_S.
STEP_BACK_M = 1.0
REGAIN_DISTANCE_TOL_M = 0.12
REGAIN_HEIGHT_TOL_M = 0.10
REGAIN_MAX_S = 30.0
#: Where the follow controller holds the aircraft: rho* = 0.075 puts the camera
#: 0.94 m from the operator's face, level with it (body 5 cm below the lens).
STANDOFF_M = 0.94
#: The bystander is taller than the operator by this much wherever she stands.
BYSTANDER_TALLER_M = 0.12

ROTATIONS = {
    "UP": None,
    "LEFT": cv2.ROTATE_90_COUNTERCLOCKWISE,  # the finger points to the image's left
    "RIGHT": cv2.ROTATE_90_CLOCKWISE,
    "DOWN": cv2.ROTATE_180,
}


@dataclass(frozen=True)
class HandView:
    """Where a gesture of the operator's puts her hand in the aircraft's picture (see
    :func:`operator_hand_views`)."""

    centre_norm: tuple[float, float]  # the hand's landmark-box centre, fractions of the 960x720 frame
    rotation_deg: float  # in-plane turn of her hand from the photo (counter-clockwise on screen)
    px_per_photo_px: float  # picture pixels per pixel of the bundled photo (life size at the standoff)
    mirrored: bool = False  # the photo is flipped: her other hand (e.g. the operator's RIGHT is her left hand)


def operator_hand_views(*, distance_m: float = STANDOFF_M) -> dict[str, HandView]:
    """For each gesture of :data:`OPERATOR_POSES`, where her hand is in the 960x720 picture
    with the aircraft where the follow holds it: her face ``distance_m`` away, centred and
    level with the lens (``step_frames`` pins it there; in the demo's flights the face
    centre stays at x 0.50-0.51, y 0.49 of the frame through the gesture steps).  Computed
    from the staging alone (the people catalogue's hand box, the arm's pose, the life-size
    photo width, the emulator's focal length), no rendering: the demo SVM's training views
    are placed here (``igate.demo.training``)."""
    from igate.emulator.camera import HEIGHT_PX, WIDTH_PX

    return {g: _hand_view("operator", arm, (WIDTH_PX / 2.0, HEIGHT_PX / 2.0), distance_m)
            for g, arm in OPERATOR_POSES.items() if g != "rest"}  # at rest the forearm hangs out of the picture


def bystander_side_hand_view(*, distance_m: float = STANDOFF_M) -> HandView:
    """Where the bystander's raised hand is in the picture side by side (step 4): the
    aircraft holds the operator at ``distance_m`` (as in :func:`operator_hand_views`) and the
    bystander's face is :data:`SIDE_BY_SIDE_OFFSET_M` from hers in the camera's frame."""
    from igate.emulator.camera import EFFECTIVE_FOCAL_PX, HEIGHT_PX, WIDTH_PX

    dr, dfw, dz = SIDE_BY_SIDE_OFFSET_M
    d = distance_m + dfw
    face = (WIDTH_PX / 2.0 + EFFECTIVE_FOCAL_PX * dr / d, HEIGHT_PX / 2.0 - EFFECTIVE_FOCAL_PX * dz / d)
    return _hand_view("bystander", BYSTANDER_POSES["UP"], face, d)


def bystander_alone_hand_view(*, distance_m: float = STANDOFF_M) -> HandView:
    """Where the bystander's raised hand is in the picture alone (step 5): she steps into
    the operator's place (:meth:`DemoScript._start_bystander`: the same face position,
    :data:`BYSTANDER_TALLER_M` higher), the aircraft still where it held the operator."""
    from igate.emulator.camera import EFFECTIVE_FOCAL_PX, HEIGHT_PX, WIDTH_PX

    face = (WIDTH_PX / 2.0, HEIGHT_PX / 2.0 - EFFECTIVE_FOCAL_PX * BYSTANDER_TALLER_M / distance_m)
    return _hand_view("bystander", BYSTANDER_POSES["UP"], face, distance_m)


def _hand_view(person: str, arm: ArmPose, face_px: tuple[float, float], distance_m: float) -> HandView:
    """The hand of ``person`` held as ``arm``, her face centre at ``face_px`` of the picture, ``distance_m`` away."""
    from igate.emulator.camera import EFFECTIVE_FOCAL_PX, HEIGHT_PX, WIDTH_PX
    from igate.emulator.people import hand_affine, load_person

    photo = load_person(person)
    k = EFFECTIVE_FOCAL_PX * (photo.width_m / photo.width_px) / distance_m
    x0, y0, x1, y1 = photo.hand_box_px
    hx, hy = hand_affine(photo, arm) @ np.array([(x0 + x1) / 2.0, (y0 + y1) / 2.0, 1.0])
    fx, fy = photo.face_center_px
    rot = arm.elbow_deg + arm.wrist_deg
    if arm.mirror:  # the whole photo flipped left to right
        hx, fx, rot = photo.width_px - hx, photo.width_px - fx, -rot
    u = face_px[0] + k * (hx - fx)
    v = face_px[1] + k * (hy - fy)
    return HandView((float(u / WIDTH_PX), float(v / HEIGHT_PX)), float(rot % 360.0), float(k), bool(arm.mirror))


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

    ``operator`` / ``bystander`` are the people's billboards (tests move and hide
    them); ``operator_person`` / ``bystander_person`` pose their arms.
    """

    def __init__(self, scene: Scene, *, operator: Person, bystander: Person, hand: Billboard,
                 hands: dict[str, np.ndarray], clock: Any,
                 on_step: Callable[[Step], None] | None = None, on_done: Callable[[], None] | None = None,
                 progress: Callable[[str], None] | None = None, scenario: bool = True) -> None:
        self.scene = scene
        self.scenario = scenario
        self.operator_person = operator
        self.bystander_person = bystander
        self.operator = operator.board
        self.bystander = bystander.board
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
        # gesture plan: (duration_s, who, pose, trial label or "" for a rest, expected transition)
        self._queue: list[tuple[float, str, str, str, str]] = []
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
        """A hand with no body, 0.7 m in front of the aircraft (for tests that stage a
        hand without a face; the demo's people gesture with their own arms)."""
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

    def _pose_of(self, who: str) -> Person:
        return self.operator_person if who == "operator" else self.bystander_person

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
        op, by = self.operator_person, self.bystander_person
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
                self._enter("gestures", "step 3: the operator's gestures (UP, LEFT, RIGHT, DOWN), her own arm")
                self._queue = []
                for g in ("UP", "LEFT", "RIGHT", "DOWN"):
                    self._queue.append((2.0, "operator", g, f"gesture-{g}", "*->GESTURE"))
                    self._queue.append((4.0, "operator", "rest", "", ""))
                self._next_gesture()
        elif self.phase == "gestures":
            if now - self._t_item >= self._queue[0][0]:
                self._queue.pop(0)
                if self._queue:
                    self._next_gesture()
                else:
                    self._step_back()
        elif self.phase == "regain":
            # Advance once the aircraft holds the standoff again, level with her face
            # (true pose), or after REGAIN_MAX_S whatever happened.
            f = op.face_world()
            dist = math.hypot(f[0] - p.x_m, f[1] - p.y_m)
            dz = abs(f[2] - (p.z_m + 0.05))
            if abs(dist - STANDOFF_M) <= REGAIN_DISTANCE_TOL_M and dz <= REGAIN_HEIGHT_TOL_M:
                if self._t_item <= 0.0:
                    self._t_item = now
                elif now - self._t_item >= 1.0:
                    self._start_side()
            else:
                self._t_item = 0.0
            if self.phase == "regain" and age >= REGAIN_MAX_S:
                self._start_side()
        elif self.phase == "side":
            if now - self._t_item >= self._queue[0][0]:
                self._queue.pop(0)
                if self._queue:
                    self._next_gesture()
                else:
                    self._start_bystander()
        elif self.phase == "bystander":
            if age >= 3.0 and by.pose != "UP":
                by.set_pose("UP")
            if age >= 8.0:
                by.set_pose("rest")
                self.bystander.visible = False
                self._close()
                self._enter("search", "step 6: nobody in view: the search sweep after 10 s")
                self._open("search", cue="nobody", expected="HOVER->SEARCH")
        elif self.phase == "search":
            if age >= 10.0 + 28.0 + 3.0:
                self._close()
                self.emulator.set_battery(15.0)
                self._enter("failsafe", "step 7: the battery reaches 15%: failsafe landing")
        elif self.phase == "failsafe":
            if not airborne and p.z_m < 0.02 and age >= 6.0:
                self._enter("end", "scenario complete")
                self.done = True
                self.on_done()

    def _step_back(self) -> None:
        """After DOWN the aircraft is ~0.4 m below her face, outside the 15 deg half
        vertical field at 0.94 m, and the gate closes on her absence: she steps back
        1 m (away from the aircraft) so that it sees her again (10 deg up from there);
        the gate reopens on her face and the follow brings it back to the standoff."""
        op = self.operator_person
        self._close()
        p = self._pose()
        f = op.face_world()
        away = np.array([f[0] - p.x_m, f[1] - p.y_m])
        away = away / max(float(np.hypot(*away)), 1e-6)
        op.set_face((f[0] + away[0] * STEP_BACK_M, f[1] + away[1] * STEP_BACK_M, f[2]))
        self._t_item = 0.0
        self._enter("regain", "  she steps back until the aircraft sees her again and holds the standoff")

    def _face_the_aircraft(self) -> None:
        """After LEFT or RIGHT she steps back in front of the aircraft, as a user would.

        A lateral gesture moves the aircraft until her hand leaves the 39 deg field (0.5-0.65 m
        in 1 s at rc 65, measured on the emulator): her face is then at the picture's edge or
        beyond it, and whether the follow's hold (2 s towards her last box) finds her again
        varied from run to run.  She walks to the standoff on the aircraft's camera axis
        (forward = (sin yaw, cos yaw)), her face at the height it had, when she is more than
        REGAIN_DISTANCE_TOL_M off it."""
        op = self.operator_person
        p = self._pose()
        f = op.face_world()
        yaw = math.radians(p.yaw_deg)
        want = (p.x_m + STANDOFF_M * math.sin(yaw), p.y_m + STANDOFF_M * math.cos(yaw))
        if math.hypot(want[0] - f[0], want[1] - f[1]) > REGAIN_DISTANCE_TOL_M:
            op.set_face((want[0], want[1], f[2]))

    def _start_side(self) -> None:
        """The bystander walks in beside the operator (both in the field of view)."""
        op, by = self.operator_person, self.bystander_person
        self._close()
        # She stands where the aircraft's camera puts her in the picture as the script
        # stages it (the camera level with the operator's face, STANDOFF_M from it, her face
        # centred), whatever the aircraft's true pose when she walks in: SIDE_BY_SIDE_OFFSET_M
        # is taken in the camera's frame (right, forward, up) from where the operator's face
        # would be.  Relative to the operator herself it varied with the hold: the regain lets
        # the standoff be off by REGAIN_DISTANCE_TOL_M (0.12 m) and the follow's 0.02-frame
        # deadband lets her sit ~1.2 deg off the axis, and at 0.82 m or 1.5 deg of yaw her
        # raised hand left the picture (rendered, H.264 round trip: no hand detected; one demo
        # of seven beside a CPU hog read it OTHER on all 31 frames, its edge finger cut).  The
        # aircraft holds still through the step once she is in (yaw 0.00 deg, 3-6 cm of drift
        # in four demos), so her picture stays put.
        from igate.emulator.camera import CAMERA_ABOVE_BODY_M

        dr, dfw, dz = SIDE_BY_SIDE_OFFSET_M
        p = self._pose()
        yaw = math.radians(p.yaw_deg)
        right, fwd = (math.cos(yaw), -math.sin(yaw)), (math.sin(yaw), math.cos(yaw))
        cam = (p.x_m, p.y_m, p.z_m + CAMERA_ABOVE_BODY_M)
        depth = STANDOFF_M + dfw
        by.set_pose("rest")
        by.board.facing_deg = op.board.facing_deg
        by.set_face((cam[0] + dr * right[0] + depth * fwd[0], cam[1] + dr * right[1] + depth * fwd[1], cam[2] + dz))
        by.visible = True
        self._enter("side", "step 4: a bystander beside the operator; she gestures (ignored), then the operator (obeyed)")
        # 3 s for both to be seen at rest, then each gestures for 2 s, with 4 s rests.
        self._queue = [(3.0, "operator", "rest", "", ""),
                       (2.0, "bystander", "UP", "side-bystander", ""),
                       (4.0, "bystander", "rest", "", ""),
                       (2.0, "operator", "RIGHT", "side-operator", "*->GESTURE"),
                       (4.0, "operator", "rest", "", "")]
        self._t_item = self.clock.now()

    def _start_bystander(self) -> None:
        """The operator leaves; the bystander steps into her place."""
        op, by = self.operator_person, self.bystander_person
        self._close()
        op.set_pose("rest")
        by.set_pose("rest")
        self.operator.visible = False
        f = op.face_world()
        by.set_face((f[0], f[1], f[2] + BYSTANDER_TALLER_M))
        self._enter("bystander", "step 5: the operator leaves; the bystander alone raises her hand")
        self._open("bystander", cue="bystander", expected="")

    def _next_gesture(self) -> None:
        self._t_item = self.clock.now()
        _dur, who, pose, label, expected = self._queue[0]
        prev = self._pose_of(who).pose
        self._pose_of(who).set_pose(pose)
        if self.phase in ("gestures", "side") and who == "operator" and pose == "rest" and prev in ("LEFT", "RIGHT"):
            self._face_the_aircraft()
        if not label:
            self._close()
        else:
            self._open(label, cue=f"{who}:{pose}", expected=expected)


def fly_scene(*, clock: Any) -> tuple[Scene, DemoScript]:
    """The world of `igate fly --drone emulator`: the operator crouches so the grounded
    camera can enrol her, stands once the aircraft is airborne, and stays (no scenario)."""
    return build_scene(clock=clock, scenario=False)


def build_scene(*, clock: Any, **kw: Any) -> tuple[Scene, DemoScript]:
    scene = Scene()
    operator = Person.stage("operator", OPERATOR_POSES, distance_m=OPERATOR_DISTANCE_M,
                            face_height_m=CROUCH_FACE_HEIGHT_M, label="operator")
    scene.add(operator.board)
    bystander = Person.stage("bystander", BYSTANDER_POSES, distance_m=OPERATOR_DISTANCE_M,
                             face_height_m=STAND_FACE_HEIGHT_M + BYSTANDER_TALLER_M, label="bystander")
    bystander.visible = False
    scene.add(bystander.board)
    hands = hand_images()
    hand = scene.add(Billboard(hands["UP"], (0.0, 0.5, 0.8), HAND_CUTOUT_HEIGHT_M * hands["UP"].shape[1] / hands["UP"].shape[0],
                               name="hand", visible=False))
    script = DemoScript(scene, operator=operator, bystander=bystander, hand=hand, hands=hands,
                        clock=clock, **kw)
    scene.script = script
    return scene, script


# ------------------------------------------------------------------ step frames
@dataclass
class _PinnedAircraft:
    """The stand-in for the emulator the script reads: a true pose the test sets."""

    pose: Any
    battery: float = 100.0

    def set_battery(self, pct: float) -> None:
        self.battery = float(pct)


def step_frames(*, renderer: Any = None, at: float = 0.5,
                side_hold: tuple[float, float] | None = None) -> dict[str, np.ndarray]:
    """One rendered frame (BGR, 960x720, the emulator's own renderer) per step of the
    demo script, without the UDP server or a flight: the real :class:`DemoScript`
    runs on a :class:`~igate.clock.ManualClock` in 0.1 s ticks while the aircraft is
    pinned where the follow controller holds it (grounded at the take-off point for
    ``enrol``, at the standoff in front of the operator's face once airborne).  Each
    trial's frame is taken at fraction ``at`` of its window; ``enrol`` and the
    ``side-rest`` moment (both people at rest, before the bystander gestures) are
    added.  ``side_hold`` = (distance_m, yaw_deg): from the regain step on (the bystander walks
    in then) the aircraft holds that far from the operator's face, turned that much, as the
    regain's tolerance and the follow's deadband let a live flight do.  For tests and for
    checking a restaged scene with MediaPipe."""
    from igate.clock import ManualClock
    from igate.emulator.camera import CAMERA_ABOVE_BODY_M, CameraPose, Renderer
    from igate.emulator.flight import Pose

    clock = ManualClock()
    rend = renderer or Renderer()
    steps: list[Step] = []
    scene, script = build_scene(clock=clock, on_step=steps.append)
    aircraft = _PinnedAircraft(Pose(clock.now(), 0.0, 0.0, 0.0, 0.0))
    script.emulator = aircraft

    def camera() -> CameraPose:
        p = aircraft.pose
        return CameraPose(p.x_m, p.y_m, p.z_m + CAMERA_ABOVE_BODY_M, p.yaw_deg)

    out: dict[str, np.ndarray] = {"enrol": rend.render(scene, camera())}
    t_side: float | None = None
    t_end = clock.now() + 300.0
    while not script.done and clock.now() < t_end:
        # Airborne level with her face (the follow converged), on the ground once the
        # failsafe has landed it.
        if script.phase == "failsafe":
            z = 0.0
        elif script.phase == "enrol":
            z = STAND_FACE_HEIGHT_M - CAMERA_ABOVE_BODY_M
        else:
            z = float(script.operator_person.face_world()[2]) - CAMERA_ABOVE_BODY_M
        f = script.operator_person.face_world()
        d, yaw = (STANDOFF_M, 0.0) if side_hold is None or script.phase not in ("regain", "side") else side_hold
        aircraft.pose = Pose(clock.now(), float(f[0]), float(f[1]) - d, z, yaw)
        script(scene, clock.now())
        if script.phase == "side" and t_side is None:
            t_side = clock.now()
        if t_side is not None and "side-rest" not in out and clock.now() >= t_side + 1.5:
            out["side-rest"] = rend.render(scene, camera())
        # Render each open trial at fraction `at` of its planned window.
        cur = script._cur
        if cur is not None and cur.name not in out:
            planned = _planned_duration(script, cur.name)
            if planned is not None and clock.now() >= cur.t_start + at * planned:
                out[cur.name] = rend.render(scene, camera())
        clock.advance(0.1)
    return out


def _planned_duration(script: DemoScript, name: str) -> float | None:
    if name.startswith(("gesture-", "side-")):
        return 2.0
    return {"follow": 15.0, "bystander": 8.0, "search": 10.0}.get(name)


def start_fly_emulator(clock: Any):
    """`igate fly --drone emulator`: a started loopback emulator staging the fly scene
    (the CLI injects this into run_fly; the caller of run_fly's factory stops it)."""
    from igate.emulator.local import start_local_emulator

    scene, script = fly_scene(clock=clock)
    emu = start_local_emulator(clock=clock, scene=scene)
    script.emulator = emu
    return emu
