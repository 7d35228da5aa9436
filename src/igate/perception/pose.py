"""MediaPipe Pose (legacy ``mp.solutions.pose``) on the region around one face: body evidence for binding.

Only ``model_complexity=1`` exists offline: MediaPipe 0.10.14's wheel ships
``pose_landmark_full.tflite`` alone (lite and heavy are downloaded on first use, which
IGate never does), so other complexities are refused.  ``static_image_mode=True``: each
call is an unrelated region (another face track, another frame), so no ROI is carried
between calls; it costs pose detection + landmarks per call (~35-80 ms per region on
the 2-core Xeon, bench/binding.py), which is why :mod:`igate.binding` asks for it only
where geometry is ambiguous.

The region is the face's reach envelope (config.binding) plus a margin, clipped to the
frame; results come back in frame pixels as :class:`igate.binding.PoseEvidence`.
"""

from __future__ import annotations

import math
import threading
from typing import Any, Iterable

import numpy as np

from igate.binding import HIDDEN_FACE_FIRST_ID, FaceRef, PoseEvidence, in_cell, require_binding_section
from igate.config import BindingConfig
from igate.perception._mp import PerceptionError, image_rgb, solutions

__all__ = ["PoseProbe", "cell_mask", "evidence_from_landmarks", "faces_near", "hidden_face_detector", "pose_region_px",
           "recheck_geometry"]

# MediaPipe Pose landmark indices
NOSE, LEFT_SHOULDER, RIGHT_SHOULDER, LEFT_ELBOW, RIGHT_ELBOW, LEFT_WRIST, RIGHT_WRIST = 0, 11, 12, 13, 14, 15, 16
HEAD = (0, 2, 5, 9, 10)  # nose, eyes, mouth corners
LEFT_HAND, RIGHT_HAND = (17, 19, 21), (18, 20, 22)  # pinky, index, thumb


def pose_region_px(face: FaceRef, image_wh_px: tuple[int, int], cfg: BindingConfig) -> tuple[int, int, int, int]:
    """(x0, y0, x1, y1) pixels: the face's reach envelope plus ``pose_region_margin_fw``, clipped."""
    bc = require_binding_section(cfg)
    f, (cx, cy) = face.width_px, face.centre_px
    m = bc.pose_region_margin_fw
    ecy = cy + bc.envelope_centre_dy_fw * f
    x0, x1 = cx - (bc.reach_x_fw + m) * f, cx + (bc.reach_x_fw + m) * f
    y0, y1 = ecy - (bc.reach_up_fw + m) * f, ecy + (bc.reach_down_fw + m) * f
    w, h = image_wh_px
    return (max(0, int(x0)), max(0, int(y0)), min(w, int(np.ceil(x1))), min(h, int(np.ceil(y1))))


def cell_mask(box_px: tuple[int, int, int, int], face: FaceRef, others: Iterable[FaceRef]) -> np.ndarray:
    """Her cell on the region ``box_px`` (x0, y0, x1, y1): True where a pixel is at least as near
    her face as any other, in widths of each face (a nearer, larger person owns more of the
    picture).  Blanking the rest before Pose keeps BlazePose from putting her head on a
    neighbour's arm: without it, on the demo's side-by-side frames (faces 1.1 fw apart), the
    bystander's pose took the operator's forearm (its elbow 2.2 fw from the bystander's face)."""
    x0, y0, x1, y1 = box_px
    yy, xx = np.mgrid[y0:y1, x0:x1].astype(np.float32)
    return np.ones(xx.shape, dtype=bool) & in_cell(xx, yy, face, others)


def evidence_from_landmarks(face_track_id: int, lm: np.ndarray | None, frame_wh_px: tuple[int, int]) -> PoseEvidence:
    """:class:`PoseEvidence` from :meth:`PoseProbe.landmarks` (None: Pose found nobody)."""
    if lm is None:
        return PoseEvidence(face_track_id=face_track_id, nose_px=None, frame_wh_px=frame_wh_px)

    def px(i: int) -> tuple[float, float]:
        return (float(lm[i, 0]), float(lm[i, 1]))

    wrists = tuple((*px(i), float(lm[i, 3])) for i in (LEFT_WRIST, RIGHT_WRIST))
    elbows = tuple(px(i) for i in (LEFT_ELBOW, RIGHT_ELBOW))
    shoulders = tuple(px(i) for i in (LEFT_SHOULDER, RIGHT_SHOULDER))
    head = tuple(px(i) for i in HEAD)
    hands = tuple(tuple(px(i) for i in side) for side in (LEFT_HAND, RIGHT_HAND))
    return PoseEvidence(face_track_id=face_track_id, nose_px=px(NOSE), wrists=wrists, elbows=elbows, head_px=head,
                        frame_wh_px=frame_wh_px, hands_px=hands, shoulders=shoulders)


class PoseProbe:
    """One MediaPipe Pose graph (full model).  ``probe(image_bgr, face, cfg)`` → PoseEvidence."""

    def __init__(self, *, model_complexity: int = 1, min_detection_confidence: float = 0.5) -> None:
        if model_complexity != 1:
            raise PerceptionError(
                f"pose model_complexity: expected 1 (the only pose model inside mediapipe 0.10.14), got {model_complexity!r}"
            )
        self._pose: Any = solutions().pose.Pose(static_image_mode=True, model_complexity=1,
                                                min_detection_confidence=float(min_detection_confidence))
        self._lock = threading.Lock()
        self.calls = 0

    def probe(self, image_bgr: np.ndarray, face: FaceRef, cfg: BindingConfig, *, other_faces: Iterable[FaceRef] = (),
              split_cells: bool | None = None) -> PoseEvidence:
        """Pose of the person whose face is ``face``; ``other_faces`` are blanked in the region first.

        ``split_cells`` (default ``binding.pose_split_cells``): blank her neighbours' cells too;
        False greys only their faces (binding's second look for a one-candidate hand,
        ``BindResult.pose_whole_needed``).

        BlazePose's detector keys on the head, so with the other faces greyed out it finds the
        person of ``face`` rather than a neighbour (measured on real composites: without it the
        pose of the region around one face was the neighbour's in about a third of close pairs).
        """
        require_binding_section(cfg)  # the config is checked before any graph is needed
        h, w = np.asarray(image_bgr).shape[:2]
        lm = self.landmarks(image_bgr, face, cfg, other_faces=other_faces, split_cells=split_cells)
        return evidence_from_landmarks(face.track_id, lm, (w, h))

    def landmarks(self, image_bgr: np.ndarray, face: FaceRef, cfg: BindingConfig, *, other_faces: Iterable[FaceRef] = (),
                  split_cells: bool | None = None) -> np.ndarray | None:
        """The 33 pose landmarks of :meth:`probe` as an array (33, 4): x, y in frame pixels, z
        (MediaPipe's depth, scaled like x: pixels), visibility; None when Pose found nobody."""
        img = np.asarray(image_bgr)
        h, w = img.shape[:2]
        bc = require_binding_section(cfg)
        x0, y0, x1, y1 = pose_region_px(face, (w, h), bc)
        if x1 - x0 < 8 or y1 - y0 < 8:
            return None
        region = np.array(img[y0:y1, x0:x1])
        others = [o for o in other_faces if o.track_id != face.track_id and o.width_px > 0]
        if others and (bc.pose_split_cells if split_cells is None else split_cells):
            region[~cell_mask((x0, y0, x1, y1), face, others)] = 128
        for o in others:
            r = 0.7 * o.width_px  # the face box plus ~20% on each side
            ox0, oy0 = int(o.centre_px[0] - r) - x0, int(o.centre_px[1] - 1.2 * r) - y0
            ox1, oy1 = int(o.centre_px[0] + r) - x0, int(o.centre_px[1] + r) - y0
            region[max(0, oy0):max(0, oy1), max(0, ox0):max(0, ox1)] = 128
        crop = image_rgb(np.ascontiguousarray(region), name=f"pose region of face track {face.track_id}")
        with self._lock:
            if self._pose is None:
                raise PerceptionError("PoseProbe is closed")
            res = self._pose.process(crop)
            self.calls += 1
        if not res.pose_landmarks:
            return None
        cw, ch = x1 - x0, y1 - y0
        return np.array([(x0 + p.x * cw, y0 + p.y * ch, p.z * cw, p.visibility) for p in res.pose_landmarks.landmark],
                        dtype=np.float64)

    def close(self) -> None:
        with self._lock:
            if self._pose is not None:
                self._pose.close()
                self._pose = None

    def __enter__(self) -> "PoseProbe":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _detect_square(face_detector: Any, img: np.ndarray, face: FaceRef, half_fw: float, *, first_id: int,
                   grey: Iterable[FaceRef] = (), geometry: Any | None = None) -> list[FaceRef]:
    """Faces on the square of ``2 * half_fw`` face widths around ``face`` (``grey`` faces greyed
    first); with ``geometry`` (:class:`igate.perception.face_filter.FaceFilterParams`) only finds
    whose six keypoints look like a face."""
    from igate.perception.types import Frame  # noqa: PLC0415

    h, w = img.shape[:2]
    r = half_fw * face.width_px
    cx, cy = face.centre_px
    x0, y0, x1, y1 = max(0, int(cx - r)), max(0, int(cy - r)), min(w, int(cx + r)), min(h, int(cy + r))
    if x1 - x0 < 16 or y1 - y0 < 16:
        return []
    crop = np.ascontiguousarray(img[y0:y1, x0:x1])
    grey = list(grey)
    if grey:
        crop = crop.copy()
        for o in grey:
            g = 0.5 * o.width_px  # the face box
            gx0, gy0 = max(0, int(o.centre_px[0] - g) - x0), max(0, int(o.centre_px[1] - g) - y0)
            gx1, gy1 = max(0, int(o.centre_px[0] + g) - x0), max(0, int(o.centre_px[1] + g) - y0)
            crop[gy0:gy1, gx0:gx1] = 128
    dets = face_detector.detect(Frame(seq=0, image_bgr=crop, t_rx=0.0, t_decoded=0.0, decode_ms=0.0))
    if geometry is not None:
        from igate.perception.face_filter import plausible_face_geometry  # noqa: PLC0415

        dets = [d for d in dets if plausible_face_geometry(d, geometry)]
    out = []
    for i, d in enumerate(dets):
        bx, by, bw, bh = d.box_px
        out.append(FaceRef(track_id=first_id - i, centre_px=(x0 + bx + bw / 2, y0 + by + bh / 2), width_px=float(bw)))
    return out


def faces_near(face_detector: Any, image_bgr: np.ndarray, face: FaceRef, cfg: BindingConfig, *,
               tracked: Iterable[FaceRef] = (), hidden_detector: Any | None = None,
               geometry: Any | None = None) -> list[FaceRef]:
    """Faces on the square of ``2 * binding.face_recheck_fw`` face widths around ``face``, and
    faces hidden beside it.

    The crop makes faces ~3x larger to the detector than in a 1280 px frame, so neighbours the
    frame-wide pass missed are found.  *Hidden faces* (``hidden_detector``, MediaPipe's
    short-range model, and ``binding.face_recheck_hidden_fw`` > 0): a face her own face hides
    from the detector (right behind or beside it) is looked for with every ``tracked`` face
    greyed out, on squares of ``2 * face_recheck_hidden_fw`` and ``2 *
    face_recheck_hidden_confirm_fw``; it counts when found on both (centres within 0.25 of its
    width) at least ``face_recheck_hidden_min_fw`` from every tracked face (config.binding says
    why).  Frame pixels, negative track ids (they belong to no track).  ``geometry``
    (:func:`recheck_geometry`): finds whose keypoints do not look like a face are no face.
    """
    bc = require_binding_section(cfg)
    img = np.asarray(image_bgr)
    out = _detect_square(face_detector, img, face, bc.face_recheck_fw, first_id=-1,
                         geometry=geometry if bc.recheck_face_geometry_all else None)
    if hidden_detector is None or not bc.face_recheck_hidden_fw > 0:
        return out
    known = list(tracked) or [face]
    if all(k.track_id != face.track_id for k in known):
        known.append(face)
    a = _detect_square(hidden_detector, img, face, bc.face_recheck_hidden_fw, first_id=HIDDEN_FACE_FIRST_ID, grey=known,
                       geometry=geometry)
    if not a:
        return out
    b = _detect_square(hidden_detector, img, face, bc.face_recheck_hidden_confirm_fw, first_id=-201, grey=known,
                       geometry=geometry)
    for u in a:
        again = any(math.hypot(u.centre_px[0] - v.centre_px[0], u.centre_px[1] - v.centre_px[1]) <= 0.25 * u.width_px
                    for v in b)
        far = all(math.hypot(u.centre_px[0] - k.centre_px[0], u.centre_px[1] - k.centre_px[1])
                  >= bc.face_recheck_hidden_min_fw * k.width_px for k in known if k.width_px > 0)
        if again and far:
            out.append(u)
    return out


def recheck_geometry(cfg: Any) -> Any | None:
    """The face-geometry test the re-check applies to its finds (``binding.recheck_face_geometry``):
    issue 17's keypoint test (:func:`igate.perception.face_filter.plausible_face_geometry`) with
    the config's perception constants; None when off.  ``cfg`` is the whole config."""
    from igate.perception.face_filter import FaceFilterParams  # noqa: PLC0415

    return FaceFilterParams.from_config(cfg.perception) if cfg.binding.recheck_face_geometry else None


def hidden_face_detector() -> Any:
    """The detector :func:`faces_near` looks for hidden faces with: MediaPipe's short-range model
    (on the greyed squares it found the face hidden behind the operator's where full range did not)."""
    from igate.perception.faces import FaceDetector  # noqa: PLC0415

    return FaceDetector(model_selection=0)
