"""Identity per face track: the issue-16 leaks closed, time advanced by hand.

Scores are cosines at the dlib operating point (tau_on 0.95, tau_off 0.93); the impostor's
0.938-0.941 are the public pair of different people measured in issue 16 (12 of 12 frames
authorized by the frame gate after a hand-over).  Cost: < 1 s.
"""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from igate.config import Config
from igate.identity.gate import R_ABSENT, SchmittGate
from igate.identity.tracks import R_AMBIGUOUS, R_LAPSED, R_NO_OPERATOR, R_OPERATOR, TrackIdentity, TrackScore

OP, IMP = 0.97, 0.94  # the operator; an impostor inside [tau_off, tau_on)
IMPOSTOR_BAND = (0.938, 0.9395, 0.941, 0.939, 0.940, 0.9385, 0.941, 0.9390, 0.9405, 0.938, 0.940, 0.941)


def ident() -> TrackIdentity:
    return TrackIdentity.from_config(Config())


def test_defaults_come_from_config() -> None:
    ti = ident()
    assert ti.tau_on == 0.95 and ti.confirm_max_age_s == 2.0


def test_the_operators_track_is_authorized_and_nothing_carries_over_after_it_ends() -> None:
    ti = ident()
    st0 = ti.update(live_track_ids=[1], scores=[TrackScore(1, OP, 0.0)], now=0.05)
    assert st0.operator_track_id == 1 and st0.reason == R_OPERATOR
    # she leaves (track 1 ends); the impostor steps into her place as track 2, 12 frames in the band
    authorized = []
    for i, s in enumerate(IMPOSTOR_BAND):
        t = 0.3 + 0.1 * i
        st_i = ti.update(live_track_ids=[2], scores=[TrackScore(2, s, t)], now=t + 0.05)
        authorized.append(st_i.authorized)
    assert authorized == [False] * 12  # the frame gate: 12 of 12 (issue 16)
    # the frame gate on the same stream, for contrast: it stays open (the measured leak)
    g = SchmittGate.from_config(Config().identity)
    g.update([(OP, 0.0)], now=0.05)
    assert all(g.update([(s, 0.3 + 0.1 * i)], now=0.35 + 0.1 * i).authorized for i, s in enumerate(IMPOSTOR_BAND))


def test_an_impostors_scored_crop_does_not_restart_the_operators_timer() -> None:
    ti = ident()
    ti.update(live_track_ids=[1, 2], scores=[TrackScore(1, OP, 0.0)], now=0.05)
    t, last = 0.1, None
    while t < 3.0:  # only the impostor is embedded from now on (a starved embedder, one face per turn)
        last = ti.update(live_track_ids=[1, 2], scores=[TrackScore(2, 0.5, t)], now=t + 0.05)
        if not last.authorized:
            break
        t += 0.1
    assert last is not None and not last.authorized
    assert t == pytest.approx(2.0, abs=0.11)  # her authorization lapsed 2.0 s after her last confirming crop
    assert last.track(1).reason in (R_ABSENT, R_LAPSED)  # the per-track gate's own absence rule, or the bound


def test_a_swap_the_tracker_merges_keeps_authorization_at_most_the_confirm_bound() -> None:
    ti = ident()
    ti.update(live_track_ids=[7], scores=[TrackScore(7, OP, 0.0)], now=0.05)
    t, open_until = 0.2, None
    for i in range(60):  # the impostor on HER track id, scoring in the band on every crop
        t = 0.2 + 0.1 * i
        if ti.update(live_track_ids=[7], scores=[TrackScore(7, IMPOSTOR_BAND[i % 12], t)], now=t + 0.05).authorized:
            open_until = t + 0.05
    assert open_until is not None and open_until <= 2.0 + 1e-9


def test_below_tau_off_closes_after_k_crops() -> None:
    ti = ident()
    ti.update(live_track_ids=[1], scores=[TrackScore(1, OP, 0.0)], now=0.0)
    states = [ti.update(live_track_ids=[1], scores=[TrackScore(1, 0.5, 0.1 * k)], now=0.1 * k) for k in (1, 2, 3)]
    assert [s.authorized for s in states] == [True, True, False]


def test_a_new_person_is_a_new_track_never_the_operators() -> None:
    ti = ident()
    ti.update(live_track_ids=[1], scores=[TrackScore(1, OP, 0.0)], now=0.0)
    st1 = ti.update(live_track_ids=[1, 2], scores=[TrackScore(2, IMP, 0.1)], now=0.1)
    assert st1.operator_track_id == 1 and not st1.track(2).authorized


def test_two_authorized_tracks_are_ambiguous_and_none_is_the_operator() -> None:
    ti = ident()
    ti.update(live_track_ids=[1], scores=[TrackScore(1, OP, 0.0)], now=0.0)
    st1 = ti.update(live_track_ids=[1, 2], scores=[TrackScore(2, 0.96, 0.1)], now=0.1)  # a photo of her
    assert st1.operator_track_id is None and st1.reason == R_AMBIGUOUS
    st2 = ti.update(live_track_ids=[1], scores=[], now=0.2)  # the photo's track ends
    assert st2.operator_track_id == 1


def test_stale_and_ended_track_crops_authorize_nothing() -> None:
    ti = ident()
    st1 = ti.update(live_track_ids=[1], scores=[TrackScore(1, OP, 0.0)], now=0.36)  # older than 0.35 s
    assert not st1.authorized and st1.reason == R_NO_OPERATOR
    st2 = ti.update(live_track_ids=[2], scores=[TrackScore(1, OP, 0.4)], now=0.45)  # track 1 ended
    assert not st2.authorized


def test_a_rejoined_track_must_reach_tau_on_again() -> None:
    ti = ident()
    ti.update(live_track_ids=[1], scores=[TrackScore(1, OP, 0.0)], now=0.0)
    ti.update(live_track_ids=[], scores=[], now=0.7)  # the tracker ended her track on a gap
    st1 = ti.update(live_track_ids=[3], scores=[TrackScore(3, 0.945, 0.8)], now=0.85)  # back, as track 3, in the band
    assert not st1.authorized
    assert ti.update(live_track_ids=[3], scores=[TrackScore(3, 0.955, 0.9)], now=0.95).operator_track_id == 3


@settings(max_examples=200, deadline=None)
@given(st.lists(st.tuples(st.integers(1, 4), st.floats(-1, 1), st.floats(0.0, 0.5)), max_size=60))
def test_at_most_one_operator_and_never_without_a_recent_confirming_crop(events) -> None:
    ti = ident()
    t = 0.0
    last_confirm: dict[int, float] = {}
    for tid, s, dt in events:
        t += dt
        st_ = ti.update(live_track_ids=[1, 2, 3, 4], scores=[TrackScore(tid, s, t)], now=t)
        if s >= 0.95:
            last_confirm[tid] = t
        assert sum(a.authorized for a in st_.tracks) <= 1 or st_.operator_track_id is None
        if st_.operator_track_id is not None:
            assert t - last_confirm[st_.operator_track_id] <= 2.0


def test_a_slow_embedder_costs_reverification_not_authorization() -> None:
    """Confirming crops 1.5 s apart (a starved embedder): the track stays authorized in between."""
    ti = ident()
    seen = []
    for k in range(40):
        t = 0.1 * k
        scores = [TrackScore(1, OP, t)] if k % 15 == 0 else []
        seen.append(ti.update(live_track_ids=[1], scores=scores, now=t).authorized)
    assert all(seen)
