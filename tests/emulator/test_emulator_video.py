"""In-image counter, H.264 encoding and Tello packetisation (no sockets)."""

from __future__ import annotations

import av
import numpy as np
import pytest

from igate.emulator.camera import CameraPose, Renderer, default_scene
from igate.emulator.counter import COUNTER_MODULUS, counter_region_px, draw_counter, read_counter
from igate.emulator.encoder import (
    NAL_IDR,
    NAL_PPS,
    NAL_SPS,
    TELLO_VIDEO_MTU,
    EncodedFrame,
    H264Encoder,
    nal_type,
    packetise,
    split_annexb,
)


@pytest.fixture(scope="module")
def rendered():
    r = Renderer()
    scene = default_scene()
    return [r.render(scene, CameraPose(0.0, 0.0, 0.85, yaw)) for yaw in np.linspace(-20, 20, 8)]


def reassemble(datagrams: list[bytes]) -> list[bytes]:
    """Client-side rule: a datagram shorter than the MTU ends an access unit."""
    out, buf = [], b""
    for d in datagrams:
        buf += d
        if len(d) < TELLO_VIDEO_MTU:
            out.append(buf)
            buf = b""
    return out




@pytest.mark.parametrize("value", [0, 1, 2, 255, 256, 12345, COUNTER_MODULUS - 1])
def test_counter_round_trip_raw(value):
    img = np.full((720, 960, 3), 128, np.uint8)
    assert read_counter(draw_counter(img, value)) == value
    assert read_counter(draw_counter(np.zeros((720, 960, 3), np.uint8), value)) == value


def test_counter_wraps_and_scales():
    img = np.full((720, 960, 3), 200, np.uint8)
    assert read_counter(draw_counter(img, COUNTER_MODULUS + 7)) == 7
    small = np.full((360, 480, 3), 90, np.uint8)
    assert read_counter(draw_counter(small, 4242)) == 4242


def test_counter_absent_or_corrupt_is_none():
    assert read_counter(np.full((720, 960, 3), 128, np.uint8)) is None
    assert read_counter(np.zeros((10, 10, 3), np.uint8)) is None
    img = draw_counter(np.full((720, 960, 3), 128, np.uint8), 999)
    x0, y0, x1, y1 = counter_region_px()
    img[y0:y1, 3 + 12 * 20: 3 + 12 * 21] = 255 - img[y0:y1, 3 + 12 * 20: 3 + 12 * 21]  # flip one data bit
    assert read_counter(img) is None  # CRC catches it


def test_encoder_idr_cadence_and_parameter_sets(rendered):
    enc = H264Encoder(fps=30, idr_interval_s=1.0)
    frames = [enc.encode(rendered[i % len(rendered)]) for i in range(61)]
    idr = [f.index for f in frames if f.is_idr]
    assert idr == [0, 30, 60]
    assert all(f.has_parameter_sets == f.is_idr for f in frames)
    # No x264 SEI banner and no B-frames: every frame is exactly one picture.
    assert all(nal_type(n) in (1, 5, 7, 8) for f in frames for n in f.nals)
    enc.close()


def test_packetisation_rules(rendered):
    enc = H264Encoder()
    for i in range(35):
        img = draw_counter(rendered[i % len(rendered)].copy(), i)
        f = enc.encode(img)
        dgs = packetise(f)
        if f.is_idr:
            assert nal_type(dgs[0][4:]) == NAL_SPS and nal_type(dgs[1][4:]) == NAL_PPS
            assert len(dgs[0]) < 64 and len(dgs[1]) < 64  # each alone, small
            body = dgs[2:]
            assert nal_type(body[0][4:]) == NAL_IDR
        else:
            body = dgs
        assert all(len(d) == TELLO_VIDEO_MTU for d in body[:-1])
        assert 0 < len(body[-1]) < TELLO_VIDEO_MTU  # the short last datagram ends the frame
    assert packetise(f, send_parameter_sets=False)[0][:4] == b"\x00\x00\x00\x01"


def test_exact_multiple_of_mtu_is_padded_short():
    # A fake slice NAL sized so that start code + NAL is exactly 2 * 1460 bytes.
    nal = bytes([0x41]) + bytes(range(256)) * 11 + b"\x01" * (2 * TELLO_VIDEO_MTU - 4 - 1 - 256 * 11)
    frame = EncodedFrame(nals=(nal,), index=3)
    assert frame.size_bytes == 2 * TELLO_VIDEO_MTU
    dgs = packetise(frame)
    assert [len(d) for d in dgs] == [TELLO_VIDEO_MTU, TELLO_VIDEO_MTU, 1]
    assert dgs[-1] == b"\x00"  # Annex-B trailing_zero_8bits
    assert split_annexb(b"".join(dgs))[0].rstrip(b"\x00") == nal
    assert [len(d) for d in packetise(frame, exact_multiple="none")] == [TELLO_VIDEO_MTU] * 2
    with pytest.raises(ValueError):
        packetise(frame, exact_multiple="maybe")


def test_stream_decodes_to_960x720_with_counters(rendered):
    enc = H264Encoder()
    datagrams = []
    for i in range(40):
        datagrams += packetise(enc.encode(draw_counter(rendered[i % len(rendered)].copy(), 100 + i)))
    dec = av.CodecContext.create("h264", "r")
    got = []
    for au in reassemble(datagrams):
        for pkt in dec.parse(au):
            got += [f.to_ndarray(format="bgr24") for f in dec.decode(pkt)]
    for pkt in dec.parse(None):
        got += [f.to_ndarray(format="bgr24") for f in dec.decode(pkt)]
    got += [f.to_ndarray(format="bgr24") for f in dec.decode(None)]
    assert len(got) >= 39
    assert all(g.shape == (720, 960, 3) for g in got)
    assert [read_counter(g) for g in got] == list(range(100, 100 + len(got)))


def test_split_annexb_handles_3_and_4_byte_start_codes():
    data = b"\x00\x00\x00\x01\x67\xaa" + b"\x00\x00\x01\x68\xbb" + b"\x00\x00\x01\x65\xcc\xdd"
    assert split_annexb(data) == [b"\x67\xaa", b"\x68\xbb", b"\x65\xcc\xdd"]


def test_encoder_rejects_bad_input():
    enc = H264Encoder()
    with pytest.raises(ValueError, match="960x3|720x960x3"):
        enc.encode(np.zeros((480, 640, 3), np.uint8))
    with pytest.raises(ValueError):
        H264Encoder(width_px=961)
    enc.close()
    with pytest.raises(RuntimeError):
        enc.encode(np.zeros((720, 960, 3), np.uint8))


def test_render_is_not_blank_and_yaw_moves_the_view(rendered):
    a, b = rendered[0], rendered[-1]
    assert a.shape == (720, 960, 3) and a.dtype == np.uint8
    assert a.std() > 20  # room + billboards, not a flat image
    assert np.abs(a.astype(int) - b.astype(int)).mean() > 10


def test_paste_handles_one_pixel_rois_and_odd_layouts():
    # Regression: a board 1 px inside the image edge on a non-C-contiguous frame made
    # cv2.warpPerspective reject its dst view ("Layout of the output array dst is incompatible").
    from igate.emulator.camera import _paste

    base = np.zeros((960, 720, 3), np.uint8).transpose(1, 0, 2)  # (720, 960, 3), transposed strides
    src = np.full((50, 40, 3), 200, np.uint8)
    for uv in (
        np.array([[958.6, 100], [1100, 100], [1100, 200], [958.6, 200]]),  # right edge: 1-2 px visible
        np.array([[-300, 100], [0.4, 100], [0.4, 200], [-300, 200]]),  # left edge
        np.array([[100, 719.5], [200, 719.5], [200, 900], [100, 900]]),  # bottom edge
    ):
        _paste(base, src, uv)
    assert base[150, 959].max() == 200 and base[150, 0].max() > 0  # drawn, not skipped
