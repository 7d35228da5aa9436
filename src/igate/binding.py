"""Hand → person binding: which face track (if any) a hand track belongs to.  Pure, fail closed.

A gesture may command only when its hand is bound to the operator's face track
(:mod:`igate.identity.tracks`) with a margin over every other face.  No binding, or an
ambiguous one, is no command with reason ``hand_not_bound``.  All lengths are in face
widths (fw) of the candidate face, so the rule does not depend on range; the constants are
``config.binding`` (defaults measured on 24 single-person real photos, see BindingConfig).

The rule, per hand track (wrist w, palm length p, MediaPipe handedness label) and face
track (centre c, width f):

1. **Geometry → candidates.**  Offset ``(dx, dy) = (w - c) / f``.  The face is a
   candidate for the hand when all three hold:

   * *reach envelope*: ``r = sqrt((dx / reach_x)^2 + ((dy - dy0) / reach_y)^2) <= 1``, an
     ellipse centred ``dy0 = envelope_centre_dy_fw`` (1.0) below the face centre, with
     ``reach_x = 4.5``, ``reach_y = 3.5`` above / ``5.0`` below its centre;
   * *same depth*: ``palm_face_ratio_min (0.25) <= p / f <= palm_face_ratio_max (1.2)``;
   * *side*: a hand labelled 'Right' (MediaPipe, un-mirrored image: it appears on the image
     right of its face) has ``dx >= -cross_body_max_fw`` (1.0), a 'Left' one
     ``dx <= +cross_body_max_fw``; applied only when the handedness score >= 0.8.

   The geometric score is ``1 - r`` (1 at the envelope centre, 0 at its edge).
   *Over a face* (``hand_over_face_refuse``, off by default: it refused the demo operator's own
   gestures across her chest).  A hand whose wrist lies over a face (any face track's, the
   candidate's own too) is not bound, before any other rule (``hand_over_face``): in the face box, widened to
   ``hand_over_face_half_width_fw`` (0.5) each side of its centre and extended
   ``hand_over_face_below_fw`` (0.6) below it (the chin and neck a hand held up in front of a
   face rests its wrist on).  Such a hand hides the face, and whose hand it is cannot be told
   from that face's geometry; Pose extended the operator's arm to a bystander's hand held there
   (igate eval binding, session 6b).  ``hand_over_face_min_cover`` (off) refuses on the hand's
   box covering a face box instead: it refused the operator's own hand beside her face.
2. **Temporal.**  A hand track bound on an earlier frame keeps its binding while both
   tracks live and the face is still a candidate (evidence ``temporal``).  Tracks end on
   gaps and jumps (:mod:`igate.perception.tracks`), so a binding never survives a
   tracker's hand-over to a new id.  Nor does it survive a change of *who* the face track
   is: when a face track becomes, or stops being, the operator's, the shell
   (:class:`igate.runtime.provenance.TrackProvenance`) drops every ``previous`` entry to it
   before the next call, so the hand is re-bound from fresh evidence (detail
   ``rebind_after_identity_change`` until then) — a bystander's hand bound to a track that a
   tracker merge later hands her authorization does not inherit it.
3. **Body evidence decides a new binding.**  Geometry alone never binds: with two
   candidates it is ambiguous by rule, and with one the hand may belong to a person whose
   face was not detected (a cap, a profile, an occluded face): on real composites every
   wrong geometric binding was such a bystander (``igate eval binding``).  MediaPipe Pose
   on a region around each candidate face (:mod:`igate.perception.pose`) gives that
   person's wrists.  A pose counts for a face only if its head is that face: its nose and
   the mean of nose, eyes and mouth corners within ``pose_nose_match_fw`` (0.3) of the face
   centre and each of them within twice that (a pose blended across two people's heads
   fails this).  Each person's Pose runs on her own cell of the picture (pixels nearer, in
   face widths, to another face are blanked: ``pose_split_cells``).  The hand is bound to the
   candidate whose pose wrist (visibility >= 0.5, on the hand's side, its forearm pointing the
   hand's way within ``pose_max_forearm_angle_deg`` 60, or folded: a hand pointing down from a
   rising forearm, bent back >= ``pose_folded_wrist_min_deg`` 120, matched on the back of Pose's
   hand too) lies within ``pose_wrist_match_fw`` (0.6) of the hand's wrist, when every other
   candidate's pose wrist on the hand's side is at least ``pose_wrist_reject_fw`` (1.5) away
   (a candidate without a pose, with someone else's, or with that wrist unseen inside the
   frame counts as 0 fw away: unknown is not evidence against her; a wrist Pose places
   outside the frame is accounted for: ``pose_outside_is_absent``).  Her cell's pose cannot
   see an arm of hers that reaches into a neighbour's cell, so where the hand's wrist lies
   outside her cell (nearer, in face widths, to another face) she is ruled out only when her pose
   on her whole region (other faces greyed, no cell split) puts no wrist there either
   (``rivals_block_outside_cell``, on since session 8: blind there, her cell pose had ruled the
   demo's bystander out of her own hand; :attr:`BindResult.pose_whole_needed` asks for it).
   ``rivals_block_on_whole_region`` (off: it refused the demo's operator beside the bystander at
   the old staging, config.binding says why) asks it of every rival.  A wrist Pose calls unseen
   (visibility below 0.5) but still places at the hand (visibility >= ``pose_match_min_visibility``
   0.3) may match; it never rules its person out.  *Arm proportions*
   (``pose_forearm_min_ratio``, off: measured at 0.45, it closed 2 of 8 bystander hands on one
   validation set and none on two fresh ones, config.binding says why): a wrist whose forearm
   (elbow to wrist) is shorter in the image than that fraction of its upper arm (shoulder to
   elbow) cannot match; it still blocks its person like any other wrist.  *One candidate*: when her cell's pose does
   not bind the hand and other faces are in the frame, Pose runs again on her whole region (other
   faces greyed, no cell split: :attr:`BindResult.pose_whole_needed`, ``pose_whole_region_single``):
   the split exists so that another candidate's pose cannot take her arm, and with one candidate
   it only cut her own arm off (igate eval binding, session 6).  Score ``1 - d / match``,
   margin = (next distance, or the reject radius when alone) - d, in fw.  Each of these was
   measured with ``igate eval binding`` (docs/binding.md).  Without pose evidence:
   ``hand_not_bound`` (``ambiguous_geometry`` / ``needs_body_evidence``);
   :attr:`BindResult.pose_needed` names the faces to run Pose on, so Pose runs only for
   hands not yet bound (once per hand track while the binding holds, rule 2).
   *Unseen faces.*  The owner of a hand is often a person whose face the frame-wide
   detector missed (small in the frame, a cap, an arm across it, or two close faces merged
   into one box); Pose on the operator's region may then extend her arm to the stranger's
   hand.  So body evidence includes a close-up face re-check: face detection on a square
   of ``2 * face_recheck_fw`` (3.0) face widths around each candidate face (where a face is
   ~3x larger to the detector than in a 1280 px frame).  A face found there that matches
   no face track (more than 0.25 fw from every tracked face) and whose envelope holds the
   hand unbinds it (``unseen_face_in_reach``); the envelope is drawn at least as wide as the
   candidate's, without the palm test (a partly hidden face's box is smaller than the face:
   ``unseen_face_as_wide_as_candidate``).  The re-check also looks for a face her own
   face hides from the detector (right behind or beside it; composite 269 of igate eval
   binding, 0.8 fw apart, bound the hidden person's hand to her): every tracked face greyed
   out, MediaPipe's short-range model on two squares around the candidate
   (``face_recheck_hidden_fw``; :func:`igate.perception.pose.faces_near`).  That pass also
   finds "faces" in raised hands (one photo's, refusing her own hands up to 7 fw away on set B):
   a find whose six keypoints do not look like a face (issue 17's test,
   :func:`igate.perception.face_filter.plausible_face_geometry`) is no face
   (``recheck_face_geometry``, on since session 9; :func:`igate.perception.pose.faces_near`).  And
   ``unseen_face_not_on_hand`` (measured, **off**) ignores a find whose centre lies inside the
   landmark box of a hand of the frame (issue 17's face-on-hand rule; the hidden pass's finds only
   with ``unseen_face_on_hand_hidden_only``): it wins back 5-11 of the operator's own hands
   per set but binds one more bystander hand on set C (a real hidden face behind a hand,
   docs/binding.md "Session 7b").  :attr:`BindResult.recheck_needed` names
   the faces to re-check, with ``pose_needed``; ``face_recheck_fw = 0`` turns it off.
4. ``require_body_evidence = false`` (not the default) restores geometry-only binding for
   a single candidate (margin = its score, at least ``min_margin``): cheaper, and unsafe
   next to people the face detector misses.
5. **At most two hands per person**: three or more hands bound to one face unbind all
   of them (``too_many_hands``).

:func:`admit` is the gesture condition: the hand is bound, to the operator's track.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Iterable, Mapping, Sequence

from igate.config import BindingConfig

__all__ = [
    "R_BOUND",
    "R_NOT_BOUND",
    "R_NOT_OPERATOR",
    "Binding",
    "BindResult",
    "FaceRef",
    "HIDDEN_FACE_FIRST_ID",
    "HandRef",
    "PoseEvidence",
    "admit",
    "bind_hands",
    "pose_due",
    "geometry_score",
    "require_binding_section",
]

R_BOUND = "bound"
R_NOT_BOUND = "hand_not_bound"  # no binding or an ambiguous one: no command
R_NOT_OPERATOR = "hand_not_operator"  # bound, but to someone else (or nobody is the operator)

# details of a binding (why it is, or is not)
D_NO_FACE = "no_face_in_reach"
D_LOW_MARGIN = "low_margin"
D_AMBIGUOUS = "ambiguous_geometry"  # two or more envelopes hold the wrist, no body evidence yet
D_NEEDS_BODY = "needs_body_evidence"  # one envelope holds it, no body evidence yet
D_UNSEEN_FACE = "unseen_face_in_reach"  # the close-up re-check found a face no track has, in reach of the hand
# Re-check finds with a track id at or below this came from the hidden-face pass (tracked faces
# greyed, :func:`igate.perception.pose.faces_near`); the plain 3 fw re-check numbers its finds -1, -2, ...
HIDDEN_FACE_FIRST_ID = -101
D_POSE_NO_MATCH = "pose_no_match"
D_POSE_AMBIGUOUS = "pose_ambiguous"
D_TOO_MANY = "too_many_hands"
D_HAND_OVER_FACE = "hand_over_face"  # the wrist lies over a face (its own included): whose hand it is cannot be seen
E_GEOMETRY, E_POSE, E_TEMPORAL, E_NONE = "geometry", "pose", "temporal", "none"


@dataclass(frozen=True, slots=True)
class FaceRef:
    """A face track as binding sees it: pixels of the frame."""

    track_id: int
    centre_px: tuple[float, float]
    width_px: float
    box_px: tuple[float, float, float, float] | None = None  # (x0, y0, x1, y1); None: a square of width_px

    @classmethod
    def from_track(cls, track: Any) -> "FaceRef":
        """From an :class:`igate.perception.tracks.Track` of faces (its latest detection's geometry)."""
        g = track.geometry
        return cls(track_id=int(track.id), centre_px=g.centre_px, width_px=float(g.size_px),
                   box_px=tuple(float(v) for v in g.box_px))

    def box(self) -> tuple[float, float, float, float]:
        if self.box_px is not None:
            return self.box_px
        (cx, cy), h = self.centre_px, self.width_px / 2.0
        return (cx - h, cy - h, cx + h, cy + h)


@dataclass(frozen=True, slots=True)
class HandRef:
    """A hand track as binding sees it: wrist and palm length in pixels, MediaPipe's handedness."""

    track_id: int
    wrist_px: tuple[float, float]
    palm_px: float
    handedness: str
    handedness_score: float
    direction: tuple[float, float] | None = None  # unit vector wrist -> middle MCP (pixels); None: unknown
    box_px: tuple[float, float, float, float] | None = None  # landmark box (x0, y0, x1, y1); None: unknown

    @classmethod
    def from_reading(cls, track_id: int, hand: Any, image_wh_px: tuple[int, int]) -> "HandRef":
        """From a :class:`igate.perception.types.HandReading` on an image of ``image_wh_px``."""
        w, h = image_wh_px
        lm = hand.landmarks_norm
        wrist = (float(lm[0, 0] * w), float(lm[0, 1] * h))
        vx, vy = float((lm[9, 0] - lm[0, 0]) * w), float((lm[9, 1] - lm[0, 1]) * h)
        n = math.hypot(vx, vy)
        x0, y0, x1, y1 = hand.box_norm
        return cls(track_id=int(track_id), wrist_px=wrist, palm_px=max(n, 1e-6), handedness=str(hand.handedness),
                   handedness_score=float(hand.score), direction=(vx / n, vy / n) if n > 0 else None,
                   box_px=(float(x0 * w), float(y0 * h), float(x1 * w), float(y1 * h)))

    @classmethod
    def from_track(cls, track: Any, image_wh_px: tuple[int, int]) -> "HandRef":
        """From an :class:`igate.perception.tracks.Track` of hands (its latest reading)."""
        return cls.from_reading(track.id, track.last, image_wh_px)


@dataclass(frozen=True, slots=True)
class PoseEvidence:
    """One MediaPipe Pose result on the region around face track ``face_track_id`` (frame pixels).

    ``wrists`` are (x, y, visibility) of the pose's wrists (landmarks 15, 16); ``nose_px`` is
    landmark 0.  ``nose_px is None`` means Pose found nobody there.
    """

    face_track_id: int
    nose_px: tuple[float, float] | None
    wrists: tuple[tuple[float, float, float], ...] = ()
    elbows: tuple[tuple[float, float], ...] = ()  # same order as wrists (13, 14); empty: unknown
    head_px: tuple[tuple[float, float], ...] = ()  # nose, eyes, mouth corners (0, 2, 5, 9, 10); empty: nose only
    frame_wh_px: tuple[int, int] | None = None  # the frame's size (wrists outside it are not its hands); None: unknown
    hands_px: tuple[tuple[tuple[float, float], ...], ...] = ()  # per wrist: the pose's pinky, index, thumb (17-22)
    shoulders: tuple[tuple[float, float], ...] = ()  # same order as wrists (11, 12); empty: unknown


@dataclass(frozen=True, slots=True)
class Binding:
    hand_track_id: int
    face_track_id: int | None  # None: not bound
    score: float  # evidence strength in [0, 1] of the chosen face (0 when unbound)
    margin: float  # over the next face: score difference (geometry) or distance gap in fw (pose)
    reason: str  # R_BOUND | R_NOT_BOUND
    detail: str  # which rule decided: an evidence kind when bound, a D_* when not
    candidates: tuple[int, ...] = ()  # face tracks whose envelope holds the wrist

    @property
    def bound(self) -> bool:
        return self.face_track_id is not None

    def to_record(self) -> dict[str, Any]:
        return {"track": self.hand_track_id, "face_track": self.face_track_id, "score": round(self.score, 4),
                "margin": round(self.margin, 4), "reason": self.reason, "detail": self.detail}


@dataclass(frozen=True, slots=True)
class BindResult:
    bindings: tuple[Binding, ...]
    pose_needed: tuple[int, ...] = field(default=())  # face tracks to run Pose on (geometry was ambiguous)
    recheck_needed: tuple[int, ...] = field(default=())  # face tracks to re-check for neighbours close up
    # face tracks to run Pose on again over the whole region (no cell split): one-candidate hands
    # the cell pose did not bind (call again with ``pose_whole``)
    pose_whole_needed: tuple[int, ...] = field(default=())

    def of(self, hand_track_id: int) -> Binding | None:
        for b in self.bindings:
            if b.hand_track_id == hand_track_id:
                return b
        return None

    def as_previous(self) -> dict[int, int]:
        """hand track -> face track of the bound hands (the next frame's ``previous``)."""
        return {b.hand_track_id: b.face_track_id for b in self.bindings if b.face_track_id is not None}


def geometry_score(hand: HandRef, face: FaceRef, cfg: Any, *, sided: bool = True, palm: bool = True) -> float | None:
    """The geometric score of ``face`` for ``hand`` (rule 1), or None when it is no candidate.

    ``sided=False`` / ``palm=False`` skip the side / same-depth test: who *could* own the hand
    (a rival, an unseen face), where the tests would be evidence for one face, not against another.
    """
    f = face.width_px
    if not f > 0:
        return None
    dx = (hand.wrist_px[0] - face.centre_px[0]) / f
    dy = (hand.wrist_px[1] - face.centre_px[1]) / f
    ry = cfg.reach_up_fw if dy < cfg.envelope_centre_dy_fw else cfg.reach_down_fw
    r = math.hypot(dx / cfg.reach_x_fw, (dy - cfg.envelope_centre_dy_fw) / ry)
    if not r <= 1.0:
        return None
    ratio = hand.palm_px / f
    if palm and not cfg.palm_face_ratio_min <= ratio <= cfg.palm_face_ratio_max:
        return None
    if sided and hand.handedness_score >= cfg.min_handedness_score:
        if hand.handedness == "Right" and dx < -cfg.cross_body_max_fw:
            return None
        if hand.handedness == "Left" and dx > cfg.cross_body_max_fw:
            return None
    return 1.0 - r


def _pose_distance_fw(hand: HandRef, face: FaceRef, ev: PoseEvidence | None, cfg: Any) -> float:
    """Nearest pose wrist of ``face``'s person that can be the hand's, in fw (inf: none)."""
    return _pose_evidence_fw(hand, face, ev, cfg)[0]


def _pose_evidence_fw(hand: HandRef, face: FaceRef, ev: PoseEvidence | None, cfg: Any) -> tuple[float, float]:
    """(match, block) distances in fw from the hand's wrist to ``face``'s person's pose wrists.

    *match*: the nearest wrist that can be this hand: visible (>= ``pose_min_visibility``),
    on the hand's side, its forearm pointing the hand's way (inf: none).  It binds.
    *block*: how near this person's arm may end to the hand, for ruling her out: 0 when Pose
    found nobody there or someone else (unknown is not evidence against her) or left a wrist
    on the hand's side unseen inside the frame (it could be the hand); else the nearest such
    wrist's distance; wrists Pose places outside the frame are accounted for
    (``pose_outside_is_absent``: the hand the detector found in the frame is not one of them).
    Counting an unseen wrist where Pose guesses it instead bound 9 bystander hands of
    ``igate eval binding`` to the operator (held in front of her face): unseen stays unknown.
    """
    if ev is None or ev.nose_px is None:
        return math.inf, 0.0
    f = face.width_px
    cx, cy = face.centre_px
    pts = ev.head_px or (ev.nose_px,)
    mx, my = sum(p[0] for p in pts) / len(pts), sum(p[1] for p in pts) / len(pts)
    if (math.hypot(ev.nose_px[0] - cx, ev.nose_px[1] - cy) > cfg.pose_nose_match_fw * f
            or math.hypot(mx - cx, my - cy) > cfg.pose_nose_match_fw * f
            or any(math.hypot(p[0] - cx, p[1] - cy) > 2.0 * cfg.pose_nose_match_fw * f for p in pts)):
        # the pose's head is not this face: it found someone else, or a blend of two people
        return math.inf, 0.0
    match = block = math.inf
    sided = len(ev.wrists) == 2 and hand.handedness_score >= cfg.min_handedness_score
    for k, (x, y, vis) in enumerate(ev.wrists):
        # Pose labels are anatomical (15 = left wrist); MediaPipe Hands' label on the
        # un-mirrored image is the anatomical opposite ('Right' = her left hand).
        if sided and k != (0 if hand.handedness == "Right" else 1):
            continue
        d = math.hypot(x - hand.wrist_px[0], y - hand.wrist_px[1]) / f
        outside = ev.frame_wh_px is not None and not (0.0 <= x < ev.frame_wh_px[0] and 0.0 <= y < ev.frame_wh_px[1])
        if outside and cfg.pose_outside_is_absent:
            continue
        if vis < cfg.pose_min_visibility:
            # Unseen: it could be the hand, so it never accounts her away (block 0); a wrist
            # Pose still places there with visibility >= pose_match_min_visibility may match.
            block = 0.0
            if vis < cfg.pose_match_min_visibility:
                continue
        else:
            block = min(block, d)
        if cfg.pose_forearm_min_ratio > 0 and k < len(ev.elbows) and k < len(ev.shoulders):
            (ex, ey), (sx, sy) = ev.elbows[k], ev.shoulders[k]
            upper = math.hypot(ex - sx, ey - sy)
            if upper > 0 and math.hypot(x - ex, y - ey) < cfg.pose_forearm_min_ratio * upper:
                continue
        if hand.direction is not None and k < len(ev.elbows):
            # The forearm (elbow -> wrist) and the hand (wrist -> middle MCP) point the same
            # way within a wrist's bend: a wrist that meets the hand but points elsewhere is
            # another arm that happens to end there.
            fx, fy = x - ev.elbows[k][0], y - ev.elbows[k][1]
            n = math.hypot(fx, fy)
            fit = _forearm_fits(fx / n, fy / n, hand.direction, cfg) if n > 0 else "straight"
            if fit is None:
                continue
            if fit == "folded" and k < len(ev.hands_px):
                # Folded over, the hand hides its own wrist from Pose, which puts the wrist
                # further down the forearm (0.52-0.74 fw from the Hands wrist on the demo's
                # DOWN) and the back of the hand (its pinky/index/thumb points) at the fold.
                d = min([d] + [math.hypot(px - hand.wrist_px[0], py - hand.wrist_px[1]) / f
                               for px, py in ev.hands_px[k]])
        match = min(match, d)
    if not ev.wrists:
        block = 0.0  # a pose without wrists accounts for none of them
    return match, block


def _forearm_fits(fx: float, fy: float, hand_dir: tuple[float, float], cfg: Any) -> str | None:
    """How a hand pointing ``hand_dir`` sits on a forearm pointing (fx, fy) (unit vectors, image
    axes): ``"straight"``, ``"folded"``, or None (it does not: another arm ending there).

    Straight on: within ``pose_max_forearm_angle_deg`` (60) of the forearm.  *Folded*: a hand
    pointing down (within 45 deg of image down) from a forearm rising to it, bent back by at
    least ``pose_folded_wrist_min_deg`` (120): the wrist flexed towards the camera, which is how
    a person points DOWN with her hand at face height (at the follow's 0.94 m standoff the
    frame shows 0.25 m below her face, so a hand pointing down below the elbow is out of view).
    Allowing every angle instead bound one more bystander hand of ``igate eval binding``.
    """
    cos = fx * hand_dir[0] + fy * hand_dir[1]
    if cos >= math.cos(math.radians(cfg.pose_max_forearm_angle_deg)):
        return "straight"
    folded = cfg.pose_folded_wrist_min_deg < 180.0 and cos <= math.cos(math.radians(cfg.pose_folded_wrist_min_deg))
    return "folded" if folded and fy < 0.0 and hand_dir[1] >= math.cos(math.radians(45.0)) else None


def hand_over_face(hand: HandRef, face: FaceRef, cfg: Any = None) -> tuple[float, bool]:
    """How much of ``face``'s box the hand's box covers (0..1), and whether the wrist lies over the
    face: inside its box widened to ``hand_over_face_half_width_fw`` each side of its centre and
    extended ``hand_over_face_below_fw`` below it (the chin and neck a hand held up in front of
    the face rests its wrist on).  Without ``cfg``: the plain box."""
    fx0, fy0, fx1, fy1 = face.box()
    wx, wy = hand.wrist_px
    cx, f = face.centre_px[0], face.width_px
    half = f * (cfg.hand_over_face_half_width_fw if cfg is not None else 0.5)
    below = f * (cfg.hand_over_face_below_fw if cfg is not None else 0.0)
    wrist_in = cx - half <= wx <= cx + half and fy0 <= wy <= fy1 + below
    if hand.box_px is None:
        return 0.0, wrist_in
    hx0, hy0, hx1, hy1 = hand.box_px
    iw, ih = min(fx1, hx1) - max(fx0, hx0), min(fy1, hy1) - max(fy0, hy0)
    area = max((fx1 - fx0) * (fy1 - fy0), 1e-9)
    return (iw * ih / area if iw > 0 and ih > 0 else 0.0), wrist_in


def _over_a_face(hand: HandRef, faces: Sequence[FaceRef], cfg: Any) -> bool:
    if not cfg.hand_over_face_refuse:
        return False
    for fc in faces:
        cover, wrist_in = hand_over_face(hand, fc, cfg)
        if wrist_in or (cfg.hand_over_face_min_cover > 0 and cover >= cfg.hand_over_face_min_cover):
            return True
    return False


def _centre_on_a_hand(face: FaceRef, hands: Sequence[HandRef], grow_frac: float) -> bool:
    """Does ``face``'s centre lie inside the box of one of ``hands`` (each grown by ``grow_frac``
    of its width / height on every side)?"""
    cx, cy = face.centre_px
    for h in hands:
        if h.box_px is None:
            continue
        x0, y0, x1, y1 = h.box_px
        gx, gy = grow_frac * (x1 - x0), grow_frac * (y1 - y0)
        if x0 - gx <= cx <= x1 + gx and y0 - gy <= cy <= y1 + gy:
            return True
    return False


def _unseen_face_in_reach(hand: HandRef, faces: Sequence[FaceRef], found: Sequence[FaceRef], cfg: Any,
                          candidate_width_px: float = 0.0, frame_hands: Sequence[HandRef] = ()) -> bool:
    """Did the close-up re-check find a face no track has, whose envelope holds the hand?

    With ``unseen_face_as_wide_as_candidate`` the found face's envelope is drawn at least as wide
    as the candidate's (``candidate_width_px``) and without the same-depth test: a partly hidden
    face's box is smaller than the face (0.71 of it on the validation composite that bound a hidden
    person's hand, docs/binding.md), and a hand the person could own is a threat whatever its size.
    """
    wide = cfg.unseen_face_as_wide_as_candidate
    for u in found:
        # The same face found twice lands within ~0.1 fw; 0.25 fw also catches two faces the
        # frame-wide pass merged into one box between them (seen at 0.8 fw apart).
        known = any(math.hypot(u.centre_px[0] - f.centre_px[0], u.centre_px[1] - f.centre_px[1]) <= 0.25 * f.width_px
                    for f in faces)
        if known:
            continue
        if (cfg.unseen_face_not_on_hand and (u.track_id <= HIDDEN_FACE_FIRST_ID or not cfg.unseen_face_on_hand_hidden_only)
                and _centre_on_a_hand(u, frame_hands, cfg.unseen_face_on_hand_grow_frac)):
            continue  # a "face" on a hand is that hand (issue 17's face-on-hand filter)
        if geometry_score(hand, u, cfg) is not None:
            return True
        if wide and geometry_score(hand, FaceRef(u.track_id, u.centre_px, max(u.width_px, candidate_width_px)), cfg,
                                   palm=False) is not None:
            return True
    return False


def in_cell(x: Any, y: Any, face: FaceRef, faces: Iterable[FaceRef]) -> Any:
    """Is (x, y) in ``face``'s Pose cell: at least as near her face as any other face, in widths
    of each face (a nearer, larger person owns more of the picture)?  Elementwise: floats give a
    bool, arrays a bool array.  The one definition of the cell: the pixels her cell pose sees
    (:func:`igate.perception.pose.cell_mask`) and the rivals a cell pose cannot speak for
    (``rivals_block_outside_cell``)."""
    def dist_fw(f: FaceRef) -> Any:
        return ((x - f.centre_px[0]) ** 2 + (y - f.centre_px[1]) ** 2) ** 0.5 / f.width_px

    own = dist_fw(face)
    mine: Any = True
    for o in faces:
        if o.track_id != face.track_id and o.width_px > 0:
            mine = mine & (own <= dist_fw(o))
    return mine


def _bind_one(hand: HandRef, faces: Sequence[FaceRef], cfg: Any, previous: Mapping[int, int],
              pose: Mapping[int, PoseEvidence] | None, need: set[int],
              recheck: Mapping[int, Sequence[FaceRef]] | None, need_recheck: set[int],
              pose_whole: Mapping[int, PoseEvidence] | None = None, need_whole: set[int] | None = None,
              frame_hands: Sequence[HandRef] = ()) -> Binding:
    scored = [(fc, geometry_score(hand, fc, cfg)) for fc in faces]
    cands = sorted(((fc, s) for fc, s in scored if s is not None), key=lambda t: -t[1])
    cand_ids = tuple(fc.track_id for fc, _ in cands)
    # Rivals: faces the side test alone keeps out of the candidates.  They can never be bound
    # (the side test is evidence *for* a face), but they may own the hand, so body evidence must
    # rule them out like any other candidate (``rivals_ignore_side``).
    rivals = [fc for fc, s in scored if s is None and cfg.rivals_ignore_side
              and geometry_score(hand, fc, cfg, sided=False) is not None]

    def unbound(detail: str) -> Binding:
        return Binding(hand.track_id, None, 0.0, 0.0, R_NOT_BOUND, detail, cand_ids)

    if _over_a_face(hand, faces, cfg):
        # Before the temporal rule too: a hand held over a face hides it, and whose hand it is
        # cannot be told from that face's geometry (``hand_over_face_refuse``).
        return unbound(D_HAND_OVER_FACE)
    prev = previous.get(hand.track_id)
    if prev is not None:
        for i, (fc, s) in enumerate(cands):
            if fc.track_id == prev:
                nxt = max((s2 for j, (_, s2) in enumerate(cands) if j != i), default=0.0)
                return Binding(hand.track_id, prev, s, s - nxt, R_BOUND, E_TEMPORAL, cand_ids)
    if not cands:
        return unbound(D_NO_FACE)
    if len(cands) == 1 and not rivals and not cfg.require_body_evidence:
        fc, s = cands[0]
        if s < cfg.min_margin:
            return unbound(D_LOW_MARGIN)
        return Binding(hand.track_id, fc.track_id, s, s, R_BOUND, E_GEOMETRY, cand_ids)
    # Geometry alone never decides: with two envelopes it is ambiguous, and with one the hand
    # may be the arm of a person whose face was not detected (measured: 8 of 225 hands of
    # real composites bound to the wrong person by geometry alone, every one of them a
    # bystander whose face the detector missed next to the operator).
    missing_recheck = cfg.face_recheck_fw > 0 and (recheck is None or
                                                   not all(fc.track_id in recheck for fc, _ in cands))
    posed = [fc for fc, _ in cands] + rivals
    if pose is None or not all(fc.track_id in pose for fc in posed) or missing_recheck:
        need.update(fc.track_id for fc in posed)
        if missing_recheck:
            need_recheck.update(fc.track_id for fc, _ in cands)
        return unbound(D_AMBIGUOUS if len(cands) > 1 or rivals else D_NEEDS_BODY)
    if cfg.face_recheck_fw > 0:
        for fc, _ in cands:
            if _unseen_face_in_reach(hand, faces, recheck[fc.track_id], cfg, candidate_width_px=fc.width_px,
                                     frame_hands=frame_hands):
                return unbound(D_UNSEEN_FACE)
    ev = sorted(((*_pose_evidence_fw(hand, fc, pose.get(fc.track_id), cfg), fc) for fc, _ in cands),
                key=lambda t: t[0])
    d0, _, best = ev[0]
    # Everyone else who could own the hand: the other candidates and the rivals.
    other_faces = [fc for _, _, fc in ev[1:]] + rivals
    others = [blk for _, blk, _ in ev[1:]] + [_pose_evidence_fw(hand, fc, pose.get(fc.track_id), cfg)[1] for fc in rivals]
    block_whole = cfg.rivals_block_on_whole_region and len(faces) > 1
    if not d0 <= cfg.pose_wrist_match_fw and len(cands) == 1 and len(faces) > 1 and cfg.pose_whole_region_single:
        # One candidate, but her cell was cut by another face's: Pose on her whole region
        # (other faces greyed, nothing else blanked) gets a second look (rule 3, *one candidate*).
        fc = cands[0][0]
        if pose_whole is None or fc.track_id not in pose_whole:
            if need_whole is not None:
                need_whole.add(fc.track_id)
                if not others or min(others) >= cfg.pose_wrist_reject_fw:
                    # asked at once: one more round, not two
                    need_whole.update(o.track_id for o in other_faces if block_whole or (
                        cfg.rivals_block_outside_cell and not in_cell(*hand.wrist_px, o, faces)))
            return unbound(D_POSE_NO_MATCH)
        d0 = min(d0, _pose_evidence_fw(hand, fc, pose_whole[fc.track_id], cfg)[0])
    # Every other candidate must be accounted for away from the hand: its nearest pose
    # wrist on the hand's side beyond the reject radius (0 when its pose is unknown or that
    # wrist unseen in the frame: it could be hers).
    if not d0 <= cfg.pose_wrist_match_fw:
        return unbound(D_POSE_NO_MATCH)
    if others and min(others) < cfg.pose_wrist_reject_fw:
        return unbound(D_POSE_AMBIGUOUS)
    # Her cell cut away whatever of her arm reaches into a neighbour's cell, so her cell's pose
    # cannot rule her out of a hand there: her whole-region pose must rule her out too
    # (``rivals_block_on_whole_region``: every rival; ``rivals_block_outside_cell``: a rival
    # whose cell does not hold the hand's wrist; the two-candidate leaks of the validation
    # composites and of the demo's side-by-side frames).
    blind = [o for o in other_faces
             if block_whole or (cfg.rivals_block_outside_cell and not in_cell(*hand.wrist_px, o, faces))]
    if others and blind:
        missing = [o.track_id for o in blind if pose_whole is None or o.track_id not in pose_whole]
        if missing:
            if need_whole is not None:
                need_whole.update(missing)
            return unbound(D_POSE_AMBIGUOUS)
        ids = {o.track_id for o in blind}
        others = [min(blk, _pose_evidence_fw(hand, o, pose_whole[o.track_id], cfg)[1]) if o.track_id in ids else blk
                  for blk, o in zip(others, other_faces)]
        if min(others) < cfg.pose_wrist_reject_fw:
            return unbound(D_POSE_AMBIGUOUS)
    nxt = min(min(others), cfg.pose_wrist_reject_fw) if others else cfg.pose_wrist_reject_fw
    return Binding(hand.track_id, best.track_id, 1.0 - d0 / cfg.pose_wrist_match_fw, nxt - d0, R_BOUND, E_POSE,
                   cand_ids)


def bind_hands(
    hands: Iterable[HandRef],
    faces: Iterable[FaceRef],
    *,
    cfg: BindingConfig,
    previous: Mapping[int, int] | None = None,
    pose: Mapping[int, PoseEvidence] | None = None,
    recheck: Mapping[int, Sequence[FaceRef]] | None = None,
    pose_whole: Mapping[int, PoseEvidence] | None = None,
) -> BindResult:
    """Bind every hand track to at most one face track (the module's rule).

    ``cfg`` is the config's binding section (:class:`igate.config.BindingConfig`; TypeError otherwise);
    ``previous`` the last frame's :meth:`BindResult.as_previous`; ``pose`` the body evidence
    per face track, when it was run (call again with it for the faces in ``pose_needed``);
    ``recheck`` the faces found close up around each face in ``recheck_needed``
    (:func:`igate.perception.pose.faces_near`); ``pose_whole`` Pose on the whole region (no cell
    split, :meth:`igate.perception.pose.PoseProbe.probe` with ``split_cells=False``) for the faces
    in ``pose_whole_needed`` (a third call).
    """
    bc = require_binding_section(cfg)
    faces = list(faces)
    prev = previous or {}
    need: set[int] = set()
    need_recheck: set[int] = set()
    need_whole: set[int] = set()
    hands = list(hands)
    out = [_bind_one(h, faces, bc, prev, pose, need, recheck, need_recheck, pose_whole, need_whole, hands)
           for h in hands]
    per_face: dict[int, int] = {}
    for b in out:
        if b.face_track_id is not None:
            per_face[b.face_track_id] = per_face.get(b.face_track_id, 0) + 1
    out = [
        Binding(b.hand_track_id, None, 0.0, 0.0, R_NOT_BOUND, D_TOO_MANY, b.candidates)
        if b.face_track_id is not None and per_face[b.face_track_id] > 2 else b
        for b in out
    ]
    return BindResult(bindings=tuple(out), pose_needed=tuple(sorted(need)), recheck_needed=tuple(sorted(need_recheck)),
                      pose_whole_needed=tuple(sorted(need_whole)))


def require_binding_section(cfg: Any) -> BindingConfig:
    """``cfg`` itself, if it is the config's binding section; TypeError otherwise (one source of
    truth: the typed section, never a whole Config or a look-alike)."""
    if not isinstance(cfg, BindingConfig):
        raise TypeError(f"expected the config's binding section (BindingConfig), got {type(cfg).__name__}")
    return cfg


def admit(binding: Binding | None, operator_track_id: int | None) -> str | None:
    """The gesture's provenance test: None = admitted, else the reason it is no command."""
    if binding is None or not binding.bound:
        return R_NOT_BOUND
    if operator_track_id is None or binding.face_track_id != operator_track_id:
        return R_NOT_OPERATOR
    return None


def pose_due(last_try_t: float | None, *, now: float, cfg: BindingConfig) -> bool:
    """Run Pose for an unbound hand track now?  At most once per ``binding.pose_retry_s`` (0.5 s).

    Pose costs 35-400 ms per region on the 2-core Xeon (bench/binding.py), more than a frame:
    a hand track that Pose could not bind is asked again only after the retry interval.
    Keep ``last_try_t`` on the hand track (``Track.state``); a new track starts at None.
    """
    bc = require_binding_section(cfg)
    if not bc.pose_enabled:
        return False
    return last_try_t is None or now - last_try_t >= bc.pose_retry_s or now < last_try_t
