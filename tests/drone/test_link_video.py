"""Video path units: Annex-B reassembly, sync gate, decoding, latest-frame buffer, watchdog.

Real H.264 (libx264 through PyAV), no sockets, ManualClock.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from drone_h264_helpers import encode_frames, frame_index_candidates, level, packetize, pad_to_multiple
from igate.clock import ManualClock
from igate.drone.video import (
    NAL_IDR,
    NAL_PPS,
    NAL_SPS,
    TELLO_VIDEO_MTU_B,
    AccessUnit,
    AnnexBReassembler,
    H264Decoder,
    LatestFrameBuffer,
    VideoReceiver,
    nal_types,
    starts_access_unit,
)
from igate.perception.types import Frame

N_FRAMES = 25  # 2.5 GOPs of 10


@pytest.fixture(scope="module")
def aus() -> list[bytes]:
    return encode_frames(N_FRAMES, gop=10)


def feed_all(r: AnnexBReassembler, dgrams: list[bytes], t0: float = 0.0, dt: float = 0.001) -> list[AccessUnit]:
    out: list[AccessUnit] = []
    for k, d in enumerate(dgrams):
        out.extend(r.feed(d, t0 + k * dt))
    return out


# --------------------------------------------------------------------------- reassembler


def test_fixture_stream_has_tello_shape(aus):
    assert NAL_SPS in nal_types(aus[0]) and NAL_PPS in nal_types(aus[0]) and NAL_IDR in nal_types(aus[0])
    assert NAL_IDR in nal_types(aus[10]) and NAL_IDR not in nal_types(aus[5])
    d = packetize(aus[0])
    assert nal_types(d[0]) == (NAL_SPS,) and nal_types(d[1]) == (NAL_PPS,)  # alone, like the Tello
    assert len(d) > 3 and all(len(x) == TELLO_VIDEO_MTU_B for x in d[2:-1])


def test_short_last_datagram_closes_the_au_at_once(aus):
    r = AnnexBReassembler()
    dgrams = packetize(aus[0])
    # every datagram but the last: nothing closes (SPS/PPS are short but hold no slice)
    for k, d in enumerate(dgrams[:-1]):
        assert r.feed(d, 10.0 + k) == []
    out = r.feed(dgrams[-1], 99.0)
    assert len(out) == 1
    au = out[0]
    assert au.data == aus[0] and au.close_reason == "short"
    assert au.t_rx == 99.0  # arrival of the LAST datagram
    assert au.n_datagrams == len(dgrams) and au.is_idr


def test_whole_stream_round_trips_byte_exact(aus):
    r = AnnexBReassembler()
    dgrams = [d for au in aus for d in packetize(au)]
    out = feed_all(r, dgrams)
    assert [a.data for a in out] == aus
    assert r.closed_short == len(aus) and r.orphan_datagrams == 0


def test_exact_multiple_of_mtu_closed_by_next_start(aus):
    padded = pad_to_multiple(aus[3])
    r = AnnexBReassembler()
    feed_all(r, [d for au in aus[:3] for d in packetize(au)])
    d3 = packetize(padded)
    assert all(len(d) == TELLO_VIDEO_MTU_B for d in d3)  # no short datagram at all
    assert feed_all(r, d3, t0=5.0) == []
    assert r.pending
    d4 = packetize(aus[4])
    assert starts_access_unit(d4[0])
    out = r.feed(d4[0], 6.0)
    assert [a.data for a in out[:1]] == [padded]
    assert out[0].close_reason == "next_start"
    assert out[0].t_rx == 5.0 + (len(d3) - 1) * 0.001  # its own last datagram, not the next frame's


def test_exact_multiple_of_mtu_closed_by_idle_timeout(aus):
    padded = pad_to_multiple(aus[3])
    r = AnnexBReassembler(idle_close_s=0.02)
    feed_all(r, packetize(padded), t0=1.0)
    t_last = r.t_last_datagram
    assert r.poll(t_last + 0.019) is None
    au = r.poll(t_last + 0.021)
    assert au is not None and au.data == padded and au.close_reason == "idle" and au.t_rx == t_last
    assert not r.pending


def test_padded_au_still_decodes_to_the_same_picture(aus):
    dec = H264Decoder()
    r = AnnexBReassembler()
    images = []
    for i, au in enumerate(aus[:6]):
        data = pad_to_multiple(au) if i == 3 else au
        for a in feed_all(r, packetize(data)):
            images += [d.image_bgr for d in dec.decode(a)]
    a = r.poll(1e9)
    if a is not None:
        images += [d.image_bgr for d in dec.decode(a)]
    assert len(images) == 6
    assert [frame_index_candidates(im, 20) for im in images] == list(range(6))


def test_second_slice_of_a_frame_does_not_start_an_access_unit():
    # first_mb_in_slice = 0 -> ue(v) '1' -> top bit set; first_mb = 5 -> '00110' -> top bit clear
    assert starts_access_unit(b"\x00\x00\x00\x01\x41\x9a\x00")
    assert not starts_access_unit(b"\x00\x00\x00\x01\x41\x30\x00")
    assert starts_access_unit(b"\x00\x00\x01\x67\x42")  # SPS, 3-byte start code
    assert starts_access_unit(b"\x00\x00\x00\x01\x09\xf0")  # AUD
    assert not starts_access_unit(b"\x12\x34\x00\x00\x01\x65")  # mid-NAL data
    assert not starts_access_unit(b"")


def test_join_mid_frame_drops_orphans_and_recovers(aus):
    r = AnnexBReassembler()
    d0 = packetize(aus[0])
    out = feed_all(r, d0[3:])  # start inside the IDR's slice data
    assert out == [] and r.orphan_datagrams == len(d0) - 3
    out = feed_all(r, [d for au in aus[1:4] for d in packetize(au)])
    assert [a.data for a in out] == aus[1:4]


def test_oversize_garbage_is_dropped_not_accumulated():
    r = AnnexBReassembler()
    start = b"\x00\x00\x00\x01\x41\x9a" + b"\x11" * (TELLO_VIDEO_MTU_B - 6)
    r.feed(start, 0.0)
    body = b"\x11" * TELLO_VIDEO_MTU_B
    for k in range(2_000_000 // TELLO_VIDEO_MTU_B + 2):
        r.feed(body, 0.0)
    assert r.oversize_drops == 1


@settings(max_examples=60, deadline=None)
@given(st.lists(st.binary(min_size=0, max_size=3000), max_size=40))
def test_reassembler_never_raises_and_only_emits_fed_bytes(chunks):
    r = AnnexBReassembler()
    out = []
    for k, c in enumerate(chunks):
        out += r.feed(c, float(k))
    last = r.poll(1e9)
    if last is not None:
        out.append(last)
    fed = b"".join(chunks)
    for a in out:
        assert a.data in fed and len(a.data) > 0


# --------------------------------------------------------------------------- decoder


def test_decoder_waits_for_sps_pps_idr(aus):
    dec = H264Decoder()
    r = AnnexBReassembler()
    images = []
    for au in aus[4:15]:  # join mid-GOP: frames 4..9 are P-frames without a reference
        for a in feed_all(r, packetize(au)):
            images += dec.decode(a)
    assert dec.dropped_unsynced == 6
    assert len(images) == 5  # frames 10..14
    assert [frame_index_candidates(i.image_bgr, N_FRAMES) for i in images] == list(range(10, 15))
    assert images[0].image_bgr.shape == (240, 320, 3) and images[0].image_bgr.dtype == np.uint8
    assert all(i.decode_ms >= 0 for i in images)


def test_decoder_output_is_bgr():
    import av
    from fractions import Fraction

    enc = av.CodecContext.create("libx264", "w")
    enc.width, enc.height, enc.pix_fmt = 64, 64, "yuv420p"
    enc.time_base = Fraction(1, 30)
    enc.options = {"preset": "ultrafast", "tune": "zerolatency"}
    img = np.zeros((64, 64, 3), np.uint8)
    img[..., 2] = 230  # pure red in BGR order
    f = av.VideoFrame.from_ndarray(img, format="bgr24")
    f.pts = 0
    data = b"".join(bytes(p) for p in enc.encode(f)) + b"".join(bytes(p) for p in enc.encode(None))
    dec = H264Decoder()
    out = dec.decode(AccessUnit(data, 0.0, 1, nal_types(data), "short"))
    b, g, r = out[0].image_bgr.reshape(-1, 3).mean(axis=0)
    assert r > 180 and b < 60 and g < 60


def test_corrupt_data_is_counted_never_raised(aus):
    dec = H264Decoder()
    r = AnnexBReassembler()
    for au in aus[:3]:
        for a in feed_all(r, packetize(au)):
            dec.decode(a)
    rng = np.random.default_rng(1)
    n_bad = 0
    for _ in range(20):
        junk = b"\x00\x00\x00\x01\x41" + rng.integers(0, 256, 800, dtype=np.uint8).tobytes()
        dec.decode(AccessUnit(junk, 0.0, 1, nal_types(junk), "short"))
        n_bad += 1
    # a truncated IDR, too
    half = aus[10][: len(aus[10]) // 2]
    dec.decode(AccessUnit(half, 0.0, 1, nal_types(half), "short"))
    assert dec.decode_errors >= 1
    # the next complete IDR decodes cleanly again
    good = []
    for au in aus[20:22]:
        for a in feed_all(r, packetize(au)):
            good += dec.decode(a)
    assert [frame_index_candidates(i.image_bgr, N_FRAMES) for i in good] == [20, 21]


def test_reopened_decoder_reuses_cached_parameter_sets(aus):
    dec = H264Decoder()
    r = AnnexBReassembler()
    for a in feed_all(r, packetize(aus[0])):
        dec.decode(a)
    dec.open()  # e.g. watchdog
    assert not dec.synced
    # the next IDR arrives WITHOUT SPS/PPS (fault: "SPS/PPS missing after a restart")
    idr_only = b"".join(n for t, n in H264Decoder._split_nals(aus[10]) if t not in (NAL_SPS, NAL_PPS))
    out = dec.decode(AccessUnit(idr_only, 0.0, 1, nal_types(idr_only), "short"))
    assert dec.param_sets_reused == 1 and len(out) == 1
    assert frame_index_candidates(out[0].image_bgr, N_FRAMES) == 10


def test_idr_without_any_parameter_sets_ever_is_dropped(aus):
    dec = H264Decoder()
    idr_only = b"".join(n for t, n in H264Decoder._split_nals(aus[10]) if t not in (NAL_SPS, NAL_PPS))
    assert dec.decode(AccessUnit(idr_only, 0.0, 1, nal_types(idr_only), "short")) == []
    assert dec.dropped_unsynced == 1 and not dec.synced


# --------------------------------------------------------------------------- latest-frame buffer


def _frame(seq: int, t_rx: float) -> Frame:
    return Frame(seq, np.zeros((2, 2, 3), np.uint8), t_rx, t_rx + 0.004, 4.0)


def test_buffer_hands_out_the_newest_and_counts_overwrites():
    clk = ManualClock(100.0)
    b = LatestFrameBuffer(clock=clk)
    assert b.get() is None
    b.put(_frame(1, 100.0))
    b.put(_frame(2, 100.033))  # frame 1 never consumed
    b.put(_frame(3, 100.066))  # frame 2 never consumed
    clk.set(100.070)
    got = b.get()
    assert got is not None and got.frame.seq == 3
    assert got.age_s == pytest.approx(0.004)
    assert b.frames_dropped == 2 and b.frames_taken == 1
    # nothing newer: asking for newer than 3 gives None; asking for any gives 3 again (not re-counted)
    assert b.get(newer_than_seq=3) is None
    assert b.get().frame.seq == 3 and b.frames_taken == 1
    b.put(_frame(4, 100.1))  # 3 was consumed: not a drop
    assert b.frames_dropped == 2
    assert b.get(newer_than_seq=3).frame.seq == 4


def test_buffer_wait_returns_when_a_frame_arrives():
    import threading

    b = LatestFrameBuffer(clock=ManualClock())
    threading.Timer(0.05, lambda: b.put(_frame(7, 1000.0))).start()
    got = b.get(newer_than_seq=0, timeout_s=5.0)
    assert got is not None and got.frame.seq == 7


# --------------------------------------------------------------------------- receiver + watchdog


def _stream(vr: VideoReceiver, clk: ManualClock, aus_: list[bytes], fps: float = 30.0) -> None:
    for au in aus_:
        for d in packetize(au):
            vr.process_datagram(d, clk.now(), source_ip="127.0.0.2")
            clk.advance(0.0002)
        vr.poll(clk.now())
        vr.check_watchdog(clk.now())
        clk.advance(1.0 / fps)


def test_receiver_frames_have_increasing_seq_and_t_rx(aus):
    clk = ManualClock(50.0)
    vr = VideoReceiver(local_ip="127.0.0.1", port=1, clock=clk, source_ip="127.0.0.2")
    vr.arm(clk.now())
    seqs, t_rxs = [], []
    for au in aus[:12]:
        _stream(vr, clk, [au])
        got = vr.buffer.get()
        seqs.append(got.frame.seq)
        t_rxs.append(got.frame.t_rx)
    assert seqs == list(range(1, 13))
    assert all(b > a for a, b in zip(t_rxs, t_rxs[1:]))
    assert vr.stats().frames_dropped == 0
    # a datagram from another address is ignored and counted
    vr.process_datagram(packetize(aus[12])[0], clk.now(), source_ip="10.0.0.9")
    assert vr.foreign_datagrams == 1


def test_watchdog_reopens_after_stall_and_frames_resume(aus):
    clk = ManualClock(50.0)
    stalls = []
    vr = VideoReceiver(local_ip="127.0.0.1", port=1, clock=clk, watchdog_s=2.0, on_stall=lambda: stalls.append(clk.now()))
    vr.arm(clk.now())
    _stream(vr, clk, aus[:8])
    last_seq = vr.buffer.get().frame.seq
    assert vr.video_reconnects == 0
    clk.advance(1.9)
    assert not vr.check_watchdog(clk.now())
    clk.advance(0.2)
    assert vr.check_watchdog(clk.now())  # 2.1 s without a new frame
    assert vr.video_reconnects == 1 and len(stalls) == 1
    assert not vr.check_watchdog(clk.now() + 1.0)  # re-armed: not again right away
    clk.advance(4.0)  # a 6 s stall in total trips it again (every watchdog_s)
    assert vr.check_watchdog(clk.now())
    assert vr.video_reconnects == 2
    # stream resumes mid-GOP: the P-frames 8, 9 are dropped until the IDR at 10
    _stream(vr, clk, aus[8:14])
    got = vr.buffer.get()
    assert got.frame.seq == last_seq + 4  # 10, 11, 12, 13; seq never restarts
    assert frame_index_candidates(got.frame.image_bgr, N_FRAMES) == 13
    assert vr.decoder.dropped_unsynced >= 2


def test_watchdog_is_quiet_while_frames_flow(aus):
    clk = ManualClock(0.0)
    vr = VideoReceiver(local_ip="127.0.0.1", port=1, clock=clk, watchdog_s=0.5)
    vr.arm(clk.now())
    _stream(vr, clk, aus)  # 25 frames at 30 fps = 0.83 s > watchdog_s
    assert vr.video_reconnects == 0
    assert vr.stats().frames_decoded == N_FRAMES


def test_level_helper_is_unambiguous():
    assert len({level(i) for i in range(N_FRAMES)}) == N_FRAMES
