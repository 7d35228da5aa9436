"""The Schmitt trigger a_t (Eq. 2) with the freshness and absence rules, under fake time."""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from igate.config import IdentityConfig
from igate.identity import gate as G
from igate.identity.gate import SchmittGate, ScoredCrop, per_frame_decisions

TAU_ON, TAU_OFF, K, AGE, ABSENT = 0.95, 0.93, 3, 0.35, 2.0


def make() -> SchmittGate:
    return SchmittGate(tau_on=TAU_ON, tau_off=TAU_OFF, k=K, max_crop_age_s=AGE, absence_close_s=ABSENT)


def test_opens_at_tau_on_and_needs_k_scored_crops_below_tau_off_to_close():
    g = make()
    t = 100.0
    st_ = g.update([ScoredCrop(0.949, t)], now=t)
    assert not st_.authorized and st_.reason == G.R_HOLD_BAND
    t += 0.1
    st_ = g.update([ScoredCrop(0.95, t)], now=t)
    assert st_.authorized and st_.reason == G.R_OPEN and st_.changed and st_.score == 0.95
    # two below, a band score resets the run, then three below close
    for s, want_open, reason in [
        (0.5, True, G.R_BELOW),
        (0.9, True, G.R_BELOW),
        (0.94, True, G.R_HOLD_BAND),
        (0.1, True, G.R_BELOW),
        (0.2, True, G.R_BELOW),
        (0.3, False, G.R_CLOSE_K),
    ]:
        t += 0.1
        st_ = g.update([ScoredCrop(s, t)], now=t)
        assert st_.authorized is want_open and st_.reason == reason, (s, st_)
    assert st_.changed and st_.below_run == 3


def test_frames_without_scores_hold_and_do_not_count_toward_k():
    g = make()
    t = 10.0
    g.update([ScoredCrop(0.99, t)], now=t)
    g.update([ScoredCrop(0.1, t + 0.1)], now=t + 0.1)
    g.update([ScoredCrop(0.1, t + 0.2)], now=t + 0.2)
    for i in range(5):  # no detection on these frames
        s = g.update([], now=t + 0.25 + i * 0.01)
        assert s.authorized and s.reason == G.R_NO_SCORE and s.score is None and s.detection_age_s is None
    s = g.update([ScoredCrop(0.1, t + 0.4)], now=t + 0.4)
    assert not s.authorized and s.reason == G.R_CLOSE_K


def test_highest_fresh_cosine_counts_and_stale_faces_are_ignored():
    g = make()
    now = 50.0
    # the stale 0.99 face (0.5 s old) must not open; the fresh faces' max (0.96) does
    s = g.update([ScoredCrop(0.99, now - 0.5), ScoredCrop(0.2, now - 0.1), ScoredCrop(0.96, now - 0.1)], now=now, n_faces=3)
    assert s.authorized and s.score == 0.96 and s.n_fresh == 2 and s.n_faces == 3
    assert s.detection_age_s == pytest.approx(0.1)
    # just under Delta_max old still counts; older does not
    g2 = make()
    assert g2.update([ScoredCrop(0.99, now - AGE + 1e-9)], now=now).authorized
    g3 = make()
    s3 = g3.update([ScoredCrop(0.99, now - AGE - 1e-6)], now=now)
    assert not s3.authorized and s3.reason == G.R_STALE and s3.detection_age_s == pytest.approx(AGE, abs=1e-5)


def test_out_of_order_and_future_crops_are_ignored():
    g = make()
    g.update([ScoredCrop(0.99, 10.0)], now=10.1)
    before = g.snapshot()
    s = g.update([ScoredCrop(0.0, 9.95)], now=10.2)  # older than the applied one
    assert s.reason == G.R_STALE and g.snapshot() == before
    s = g.update([ScoredCrop(0.0, 10.5)], now=10.2)  # from the future
    assert s.reason == G.R_STALE and g.snapshot() == before


def test_absence_closes_after_gate_absence_close_s_since_last_scored_crop():
    g = make()
    g.update([ScoredCrop(0.99, 20.0)], now=20.1)
    assert g.update([], now=21.99).authorized
    s = g.update([], now=22.0)
    assert not s.authorized and s.reason == G.R_ABSENT and s.changed
    # it re-opens on the next good fresh crop
    assert g.update([ScoredCrop(0.99, 22.1)], now=22.2).authorized


def test_from_config_takes_the_embedders_own_thresholds():
    g = SchmittGate.from_config(IdentityConfig())
    assert (g.tau_on, g.tau_off, g.k, g.max_crop_age_s, g.absence_close_s) == (0.95, 0.93, 3, 0.35, 2.0)
    g = SchmittGate.from_config(IdentityConfig(embedder="arcface_onnx"))
    assert (g.tau_on, g.tau_off) == (0.55, 0.45)


@pytest.mark.parametrize(
    "kw",
    [dict(tau_on=0.5, tau_off=0.6), dict(tau_on=float("nan"), tau_off=0.1), dict(k=0), dict(absence_close_s=0.0)],
)
def test_bad_parameters_raise(kw):
    args = dict(tau_on=0.9, tau_off=0.8, k=3, max_crop_age_s=0.35, absence_close_s=2.0)
    args.update(kw)
    with pytest.raises(ValueError):
        SchmittGate(**args)


def test_per_frame_baseline():
    assert per_frame_decisions([0.96, None, 0.94, 0.95], tau=0.95) == [True, False, False, True]


def test_record_fields():
    rec = make().update([ScoredCrop(0.97, 1.0)], now=1.1, n_faces=2).to_record()
    assert rec["gate_authorized"] is True and rec["gate_score"] == 0.97 and rec["gate_n_faces"] == 2
    assert rec["gate_detection_age_s"] == pytest.approx(0.1)


# ----------------------------------------------------------------------------- properties

# One frame: time step, then 0..3 faces each (score, age).
face = st.tuples(st.floats(-1.0, 1.0, allow_nan=False), st.floats(0.0, 1.0))
frame = st.tuples(st.floats(0.0, 0.8), st.lists(face, max_size=3))
frames = st.lists(frame, min_size=1, max_size=60)


def run(seq):
    g = make()
    t = 1000.0
    out = []
    for dt, faces in seq:
        t += dt
        crops = [ScoredCrop(s, t - age) for s, age in faces]
        prev = g.snapshot()
        state = g.update(crops, now=t)
        out.append((t, crops, prev, state))
    return g, out


def fresh_scores(crops, t, last_t_rx):
    return [
        c.score
        for c in crops
        if 0.0 <= t - c.t_rx <= AGE and (last_t_rx is None or c.t_rx >= last_t_rx)
    ]


@settings(max_examples=300, deadline=None)
@given(frames)
def test_property_never_opens_below_tau_on(seq):
    _, out = run(seq)
    for t, crops, (was_open, _, last), state in out:
        if state.authorized and not was_open:
            fs = fresh_scores(crops, t, last)
            assert fs and max(fs) >= TAU_ON


@settings(max_examples=300, deadline=None)
@given(frames)
def test_property_never_closes_before_k_scored_crops_below_tau_off(seq):
    _, out = run(seq)
    below_run = 0
    for t, crops, (was_open, _, last), state in out:
        fs = fresh_scores(crops, t, last)
        if fs:
            below_run = below_run + 1 if max(fs) < TAU_OFF else 0
        if was_open and not state.authorized:
            # closed: either k consecutive scored crops below tau_off, or the absence timer
            if state.reason == G.R_CLOSE_K:
                assert below_run >= K
            else:
                assert state.reason == G.R_ABSENT
                assert last is None or t - (state.last_scored_t_rx or last) >= ABSENT
        if state.reason == G.R_ABSENT:
            below_run = 0


@settings(max_examples=300, deadline=None)
@given(frames, st.lists(st.floats(-1.0, 1.0, allow_nan=False), min_size=1, max_size=3), st.floats(AGE + 1e-3, 5.0))
def test_property_stale_crops_never_change_the_state(seq, stale_scores, stale_age):
    g, out = run(seq)
    t = out[-1][0] + 0.01
    twin = make()
    twin._authorized, twin._below_run, twin._last_scored_t_rx = g.snapshot()
    a = g.update([ScoredCrop(s, t - stale_age) for s in stale_scores], now=t)
    b = twin.update([], now=t)
    assert g.snapshot() == twin.snapshot() and a.authorized == b.authorized


@settings(max_examples=300, deadline=None)
@given(frames, st.floats(ABSENT, 30.0), st.lists(st.floats(-1.0, 1.0, allow_nan=False), max_size=3))
def test_property_absence_timer_always_closes(seq, gap_s, stale_scores):
    g, out = run(seq)
    t_last = g.snapshot()[2]
    t = out[-1][0]
    base = t if t_last is None else max(t, t_last)
    now = (t_last if t_last is not None else t) + gap_s
    now = max(now, base)
    # only stale crops (or none) arrive in the gap
    s = g.update([ScoredCrop(x, now - AGE - 0.01) for x in stale_scores], now=now)
    if t_last is None or now - t_last >= ABSENT:
        assert not s.authorized
