"""The demo's side-by-side step, bound by the product's own binding at holds a live flight reaches.

``igate.demo.scene.step_frames(side_hold=...)`` renders the real script with the aircraft held
off its nominal hold from the regain step on (the standoff off by 0.08 m and 1.2 deg of yaw:
inside the regain's 0.12 m tolerance and the follow's 0.02-frame deadband); each frame goes
through the emulator's H.264 encoder and the host's decoder (3000 kbit/s, as flown), then the
real MediaPipe face detection, Hands, Pose and close-up re-check bind it
(:func:`igate.perception.evidence.gather_evidence`, what the flight's body-evidence worker runs).

Known answers: the bystander's raised hand is bound to nobody's face but possibly her own (never
the operator's), and the operator's RIGHT gesture beside her is bound to the operator.  Session 8
found the old staging (faces ~1 fw apart) binding the bystander's hand to the operator at the
off-nominal hold, and the operator's gesture refused on about half the frames.

Cost: ~2.5 s of rendering per hold, ~1 s of H.264, 2-6 Pose calls per frame (~0.1 s each idle):
~15 s in all idle; slow-marked.
"""

from __future__ import annotations

import numpy as np
import pytest

from igate.config import load_config

pytestmark = pytest.mark.slow

HOLDS = {"nominal": None, "off": (0.86, 1.2)}


def _h264(img: np.ndarray, n: int = 12) -> np.ndarray:
    """The last of ``n`` encodes of ``img`` as the host decodes it (P-frames after the IDR)."""
    from igate.drone.video import AccessUnit, H264Decoder, nal_types
    from igate.emulator.encoder import H264Encoder

    dec, out = H264Decoder(), None
    with H264Encoder() as enc:
        for _ in range(n):
            data = b"".join(b"\x00\x00\x00\x01" + nal for nal in enc.encode(img).nals)
            for pic in dec.decode(AccessUnit(data, 0.0, 1, nal_types(data), "short")):
                out = pic.image_bgr
    assert out is not None, "the decoder returned no picture"
    return np.ascontiguousarray(out)


@pytest.fixture(scope="module")
def bound():
    """hold -> step -> [(wrist x px, bound face centre x px or None)] and the faces' centres."""
    from igate.analysis.binding_eval import face_geometry
    from igate.binding import FaceRef, HandRef, bind_hands
    from igate.demo.scene import step_frames
    from igate.perception.evidence import gather_evidence
    from igate.perception.faces import FaceDetector
    from igate.perception.hands import HandDetector
    from igate.perception.pose import PoseProbe, faces_near, hidden_face_detector
    from igate.perception.types import Frame

    cfg = load_config()
    out = {}
    with FaceDetector.from_config(cfg.perception) as fd, hidden_face_detector() as hfd, PoseProbe() as pp, \
            HandDetector(static_image_mode=True, max_num_hands=2) as hd:
        for name, hold in HOLDS.items():
            frames = step_frames(side_hold=hold)
            out[name] = {}
            for step in ("side-bystander", "side-operator"):
                img = _h264(frames[step])
                frame = Frame(seq=0, image_bgr=img, t_rx=0.0, t_decoded=0.0, decode_ms=0.0)
                faces = [FaceRef(track_id=i + 1, centre_px=g.centre_px, width_px=g.size_px, box_px=g.box_px)
                         for i, g in enumerate(face_geometry(f) for f in fd.detect(frame))]
                hands = [HandRef.from_reading(i + 1, h, (frame.width_px, frame.height_px))
                         for i, h in enumerate(hd.detect(frame))]
                res = bind_hands(hands, faces, cfg=cfg.binding)
                if res.pose_needed:
                    res = gather_evidence(img, hands, faces, cfg=cfg.binding, probe=pp,
                                          recheck=lambda im, f: faces_near(fd, im, f, cfg.binding, tracked=faces,
                                                                           hidden_detector=hfd),
                                          pose_faces=res.pose_needed, recheck_faces=res.recheck_needed).result
                by_id = {f.track_id: f for f in faces}
                out[name][step] = (
                    [(h.wrist_px[0], by_id[res.of(h.track_id).face_track_id].centre_px[0]
                      if res.of(h.track_id).face_track_id is not None else None, res.of(h.track_id).detail)
                     for h in hands],
                    sorted((f.centre_px[0], f.width_px) for f in faces))
    return out


@pytest.mark.parametrize("hold", sorted(HOLDS))
def test_the_bystanders_raised_hand_is_never_bound_to_the_operator(bound, hold) -> None:
    hands, faces = bound[hold]["side-bystander"]
    assert len(faces) == 2 and len(hands) == 1, (hands, faces)
    (by_x, _), (op_x, _) = faces  # she stands on the image's left of the operator
    (wrist_x, face_x, detail), = hands
    assert wrist_x < by_x  # her raised hand, beside her own face
    assert face_x != op_x, f"her hand bound to the operator ({detail})"


@pytest.mark.parametrize("hold", sorted(HOLDS))
def test_the_operators_gesture_beside_her_is_bound_to_the_operator(bound, hold) -> None:
    hands, faces = bound[hold]["side-operator"]
    assert len(faces) == 2 and len(hands) == 1, (hands, faces)
    _, (op_x, _) = faces
    (_, face_x, detail), = hands
    assert face_x == op_x, f"the operator's own gesture not bound to her ({detail})"
