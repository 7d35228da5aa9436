"""Face and hand tracks: Hypothesis invariants of the tracker and known answers on real video.

Cost: ~6 s at load 2, ~25 s at load 25 (face detection + hands over every 2nd frame of the
195-frame test video at 640x360, cached for the module).
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from igate.config import Config
from igate.perception.tracks import (
    END_AMBIGUOUS,
    END_GAP,
    END_JUMP,
    END_RESET,
    Geometry,
    TrackLimits,
    Tracker,
    face_tracker,
    hand_tracker,
)
from shared_testdata import MEDIAPIPE_WARNINGS, small_video_frames

pytestmark = MEDIAPIPE_WARNINGS

LIMITS = TrackLimits(max_gap_s=0.5, max_jump_sizes=1.0, max_scale_ratio=1.5)


def _geo(d: tuple[float, float, float]) -> Geometry:
    x, y, s = d
    return Geometry(centre_px=(x, y), size_px=s, box_px=(x - s / 2, y - s / 2, x + s / 2, y + s / 2))


# --------------------------------------------------------------------------- invariants

detection = st.tuples(st.floats(0, 600), st.floats(0, 400), st.floats(10, 80))
frames = st.lists(
    st.tuples(st.floats(0.0, 0.8), st.lists(detection, max_size=4)),  # (dt since last frame, detections)
    min_size=1,
    max_size=40,
)


@settings(max_examples=150, deadline=None)
@given(frames)
def test_ids_never_reused_and_no_track_survives_a_jump_or_gap(seq) -> None:
    tr: Tracker = Tracker(kind="x", limits=LIMITS, geometry=_geo)
    t = 0.0
    last_obs: dict[int, tuple[float, Geometry]] = {}
    dead: set[int] = set()
    max_id = 0
    for dt, dets in seq:
        t += dt
        before = {tk.id for tk in tr.tracks}
        up = tr.update(dets, now=t)
        after = {tk.id for tk in up.tracks}
        assert not (after & dead), "an ended id came back"
        dead |= before - after
        assert {i for i, _ in up.ended} == before - after
        if up.started:  # nothing unmatched coasts beside a newcomer
            assert set(up.matched) | set(up.started) == after
        for tid in up.started:
            assert tid > max_id, "a new track must get a fresh id"
            max_id = tid
        assert len(set(up.assignment)) == len(dets), "one detection per track per frame"
        for j, tid in enumerate(up.assignment):
            g = _geo(dets[j])
            if tid in last_obs and tid not in up.started:
                t_prev, g_prev = last_obs[tid]
                # the association never carries an id across a jump or a gap
                assert LIMITS.allows(g_prev, g), (g_prev, g)
                assert t - t_prev <= LIMITS.max_gap_s
            last_obs[tid] = (t, g)


@settings(max_examples=200, deadline=None)
@given(st.floats(0, 500), st.floats(0, 300), st.floats(10, 80), st.floats(1.0001, 20.0), st.floats(0, 6.283))
def test_a_jump_beyond_the_limit_always_ends_the_track(x, y, s, k, angle) -> None:
    tr: Tracker = Tracker(kind="x", limits=LIMITS, geometry=_geo)
    first = tr.update([(x, y, s)], now=0.0).assignment[0]
    d = k * LIMITS.max_jump_sizes * s
    moved = (x + d * np.cos(angle), y + d * np.sin(angle), s)
    up = tr.update([moved], now=0.1)
    assert up.assignment[0] != first  # a new id ...
    assert (first, END_JUMP) in up.ended  # ... and the old track ended on the same update
    assert first not in {tk.id for tk in up.tracks}


def test_time_going_backwards_ends_every_track() -> None:
    tr: Tracker = Tracker(kind="x", limits=LIMITS, geometry=_geo)
    a = tr.update([(10, 10, 20)], now=5.0).assignment[0]
    up = tr.update([(10, 10, 20)], now=1.0)
    assert (a, END_RESET) in up.ended and up.assignment[0] != a


def test_limits_refuse_nonsense() -> None:
    with pytest.raises(ValueError):
        TrackLimits(max_gap_s=0.0, max_jump_sizes=1.0, max_scale_ratio=1.5)
    with pytest.raises(ValueError):
        TrackLimits(max_gap_s=0.5, max_jump_sizes=1.0, max_scale_ratio=1.0)


def test_two_crossing_tracks_keep_their_ids_by_assignment() -> None:
    # Two faces 1.5 sizes apart moving towards each other by 0.4 sizes per frame: the
    # optimal assignment keeps each id on its own face (a greedy nearest-first matcher
    # would also do here; the point is the ids follow the motion).
    tr: Tracker = Tracker(kind="x", limits=LIMITS, geometry=_geo)
    up = tr.update([(100, 100, 40), (160, 100, 40)], now=0.0)
    a, b = up.assignment
    for k in range(1, 4):
        up = tr.update([(160 - 8 * k, 100, 40), (100 + 8 * k, 100, 40)], now=0.1 * k)
        assert up.assignment == (b, a)


AMBIG = TrackLimits(max_gap_s=0.6, max_jump_sizes=1.0, max_scale_ratio=1.5, ambiguity_ratio=2.0)


def test_a_face_between_two_tracks_is_nobody_s_continuation() -> None:
    """The demo's swap (session 6, 960x720): as the operator left the side-by-side step her face
    moved 0.9 fw from her track and landed 0.71 fw from the bystander's; the assignment gave it to
    the bystander's track, which inherited her authorization.  Now it is a new track and both end."""
    tr: Tracker = Tracker(kind="face", limits=AMBIG, geometry=_geo)
    op, by = tr.update([(0.376 * 960, 0.501 * 720, 220), (0.157 * 960, 0.298 * 720, 200)], now=0.0).assignment
    up = tr.update([(0.166 * 960, 0.497 * 720, 220)], now=0.23)
    (new,) = up.assignment
    assert new not in (op, by) and new in up.started
    assert dict(up.ended) == {op: END_JUMP, by: END_AMBIGUOUS} or dict(up.ended) == {op: END_AMBIGUOUS, by: END_JUMP}
    off = Tracker(kind="face", limits=LIMITS, geometry=_geo)  # ambiguity_ratio 0: the old rule took a side
    off.update([(0.376 * 960, 0.501 * 720, 220), (0.157 * 960, 0.298 * 720, 200)], now=0.0)
    assert off.update([(0.166 * 960, 0.497 * 720, 220)], now=0.23).started == ()


def test_people_side_by_side_keep_their_ids_under_the_ambiguity_rule() -> None:
    # two faces 1.2 face widths apart, each jittering by 0.05 fw: nothing rivals either match
    tr: Tracker = Tracker(kind="face", limits=AMBIG, geometry=_geo)
    a, b = tr.update([(300, 300, 100), (420, 300, 100)], now=0.0).assignment
    rng = np.random.default_rng(0)
    for k in range(1, 30):
        jx, jy = rng.uniform(-5, 5, 2)
        up = tr.update([(300 + jx, 300 + jy, 100), (420 - jx, 300 - jy, 100)], now=0.13 * k)
        assert up.assignment == (a, b) and not up.ended


@settings(max_examples=150, deadline=None)
@given(frames)
def test_no_match_survives_a_rival_within_the_ambiguity_ratio(seq) -> None:
    tr: Tracker = Tracker(kind="x", limits=AMBIG, geometry=_geo)
    t = 0.0
    for dt, dets in seq:
        t += dt
        prev = {tk.id: tk.geometry for tk in tr.tracks if t - tk.last_t <= AMBIG.max_gap_s}
        up = tr.update(dets, now=t)
        geos = [_geo(d) for d in dets]

        def dist(g_prev: Geometry, g: Geometry) -> float:
            return float(np.hypot(g.centre_px[0] - g_prev.centre_px[0], g.centre_px[1] - g_prev.centre_px[1]) / g_prev.size_px)

        for j, tid in enumerate(up.assignment):
            if tid in up.started:
                continue
            d = dist(prev[tid], geos[j])
            for other, g_o in prev.items():  # no other track could have been this detection
                if other != tid and AMBIG.allows(g_o, geos[j]):
                    assert dist(g_o, geos[j]) > AMBIG.ambiguity_ratio * d
            for k, g in enumerate(geos):  # no other detection could have been this track
                if k != j and AMBIG.allows(prev[tid], g):
                    assert dist(prev[tid], g) > AMBIG.ambiguity_ratio * d


# --------------------------------------------------------------------------- real video


@pytest.fixture(scope="module")
def video_detections():
    """Faces and hands of every frame of the shared video (640x360, 25 fps), computed once."""
    from igate.perception.faces import FaceDetector
    from igate.perception.hands import HandDetector

    out = []
    with FaceDetector() as fd, HandDetector(max_num_hands=1) as hd:  # one hand in the clip; 2 re-runs palm detection every frame
        for f in small_video_frames(keep=lambda s: s % 2 == 0):  # 12.5 Hz, about the deployed face/hand rates
            out.append((f.t_rx, f.image_bgr.shape[1::-1], fd.detect(f), hd.detect(f)))
    return out


def test_the_womans_face_is_one_track_through_the_video(video_detections) -> None:
    tr = face_tracker(Config().tracking)
    ids = set()
    for t, _, faces, _ in video_detections:
        up = tr.update(faces, now=t)
        ids |= set(up.assignment)
    n_with_face = sum(1 for _, _, faces, _ in video_detections if faces)
    assert n_with_face > 75  # of 98 frames
    assert len(ids) == 1  # one person, one id, for the whole clip


def test_a_detection_gap_longer_than_the_limit_is_a_new_face_track(video_detections) -> None:
    cfg = Config()
    tr = face_tracker(cfg.tracking)
    ids_before, ids_after, ended = set(), set(), []
    t_cut = video_detections[40][0]
    for t, _, faces, _ in video_detections:
        if t_cut <= t < t_cut + cfg.tracking.face_max_gap_s + 0.1:  # nothing detected for 0.7 s
            continue
        up = tr.update(faces, now=t)
        ended += up.ended
        (ids_before if t < t_cut else ids_after).update(up.assignment)
    assert len(ids_before) == 1 and len(ids_after) == 1 and ids_before != ids_after
    assert ended and ended[0] == (next(iter(ids_before)), END_GAP)


def test_a_jump_of_the_face_is_a_new_track(video_detections) -> None:
    """Shift the detections by 1.5 face widths from the 50th frame on (another person taking her place)."""
    from dataclasses import replace

    tr = face_tracker(Config().tracking)
    ids = []
    for k, (t, _, faces, _) in enumerate(video_detections):
        if k >= 50:
            faces = [replace(f, box_norm=(f.box_norm[0] + 1.5 * f.box_norm[2], *f.box_norm[1:])) for f in faces]
        up = tr.update(faces, now=t)
        ids.append((k, set(up.assignment)))
    before = set().union(*(s for k, s in ids if k < 50))
    after = set().union(*(s for k, s in ids if k >= 50))
    assert len(before) == 1 and len(after) == 1 and not (before & after)


def test_the_hand_is_one_track_while_it_is_up(video_detections) -> None:
    wh = video_detections[0][1]
    tr = hand_tracker(Config().tracking, image_wh_px=wh)
    per_frame = []
    for t, _, _, hands in video_detections:
        up = tr.update(hands, now=t)
        per_frame.append(up.assignment)
    ids = [a for frame in per_frame[30:] for a in frame]
    assert len(ids) > 50
    # MediaPipe loses the hand briefly a few times; with the 0.5 s gap a long-held hand keeps
    # its id: the most common id covers nearly all readings.
    top = max(set(ids), key=ids.count)
    assert ids.count(top) / len(ids) > 0.9


def test_per_track_state_lives_and_dies_with_its_track() -> None:
    tr: Tracker = Tracker(kind="x", limits=LIMITS, geometry=_geo)
    up = tr.update([(10, 10, 20)], now=0.0)
    up.tracks[0].state["ema"] = 42
    up = tr.update([(12, 10, 20)], now=0.1)
    assert up.tracks[0].state == {"ema": 42}
    up = tr.update([(12, 10, 20)], now=1.0)  # after the gap: a new track, a fresh slot
    assert up.tracks[0].state == {} and up.tracks[0].id == 2


def test_trackers_take_the_typed_tracking_section_only() -> None:
    with pytest.raises(TypeError, match="tracking section"):
        face_tracker(Config())  # the whole config is not the section
    with pytest.raises(TypeError, match="tracking section"):
        hand_tracker(Config().binding, image_wh_px=(960, 720))  # nor is another section
