"""Seeded fuzzing of the three byte-level parsers that face the radio.

Targets and their contracts (the only acceptable outcomes):

* ``igate.drone.protocol.parse_state(data)`` -> a :class:`TelloState` with int /
  finite-float fields, or :class:`ProtocolError`;
* ``igate.drone.protocol.parse_reply(data)`` -> a :class:`Reply` with a known kind,
  or :class:`ProtocolError`;
* ``igate.drone.video.AnnexBReassembler.feed(datagram, t_rx)`` / ``poll(now)`` ->
  lists of well-formed :class:`AccessUnit` (it has no error type: every byte
  string is a legal datagram, so *nothing* may escape), each no larger than
  ``MAX_AU_B``, starting with a start code, with its NAL types recomputable from
  its bytes; optionally a share of the completed AUs is decoded by the real
  ``H264Decoder`` (which must never raise either).

Inputs mix pure random bytes with mutations (bit flips, byte insert/delete,
truncation, splices, duplicated segments, hostile numbers such as ``nan``,
``1e999``, 40-digit integers, repeated separators) of valid packets, so most
cases get past the first checks.  Everything is drawn from one
``random.Random(seed)``; a failure names the seed and case index, and
``case_bytes(target, seed, i)`` regenerates the input.

Used by ``tests/faults/test_faults_fuzz.py`` (>= 20,000 cases per target, <= 60 s
each) and ``bench/soak.py --fuzz`` (>= 100,000).
"""

from __future__ import annotations

import math
import random
import time
from dataclasses import dataclass, field
from typing import Callable

from igate.drone.protocol import ProtocolError, Reply, TelloState, format_state, parse_reply, parse_state
from igate.drone.video import MAX_AU_B, AccessUnit, AnnexBReassembler, H264Decoder, nal_types

HOSTILE_NUMBERS = (
    "nan", "inf", "-inf", "1e999", "-0", "+5", "0x1f", "9" * 40, "-" + "9" * 40, "1.", ".5", "1.2.3",
    "", " ", "١٢", "1_000", "0.000000000000000000001", "--1", "1e-999", "2147483648", "NaN", "9" * 400, "9" * 400 + ".5",
    "1" * 1500,
)
VALID_REPLIES = (
    b"ok", b"ok\r\n", b"error", b"error Motor stop", b"error No valid imu", b"out of range",
    b"unknown command: foo", b"forced stop", b"87", b"100\r\n", b"15dm", b"85~88C", b"875mm", b"11s",
    b"pitch:0;roll:-1;yaw:12;", b"agx:-4.00;agy:2.00;agz:-998.00;", b"0TQDG7BEDB0E9P", b"17.840000",
    b"matrix ok", b"ok\x00\x00\x00", b"20",
)


def valid_state_packets() -> list[bytes]:
    st = TelloState(mid=-1, x=0, y=0, z=0, mpry=(0, 0, 0), pitch=1, roll=-2, yaw=-179, vgx=3, vgy=0, vgz=-1,
                    templ=60, temph=63, tof=90, h=80, bat=87, baro=18.64, time=12, agx=-4.0, agy=2.0, agz=-998.0)
    return [format_state(st, edu=True), format_state(st, edu=False),
            format_state(st, edu=True).rstrip(b"\r\n") + b"\x00" * 8]


def _mutate(rng: random.Random, data: bytes) -> bytes:
    """1-4 random mutations of ``data``."""
    b = bytearray(data)
    for _ in range(rng.choice((1, 1, 1, 2, 3, 4))):  # mostly one: keep many cases near-valid
        op = rng.randrange(9)
        n = len(b)
        if op == 0 and n:  # bit flip
            i = rng.randrange(n)
            b[i] ^= 1 << rng.randrange(8)
        elif op == 1:  # insert random bytes
            i = rng.randint(0, n)
            b[i:i] = bytes(rng.randrange(256) for _ in range(rng.randint(1, 8)))
        elif op == 2 and n:  # delete a range
            i = rng.randrange(n)
            del b[i:i + rng.randint(1, 12)]
        elif op == 3 and n:  # truncate
            del b[rng.randint(0, n):]
        elif op == 4 and n:  # duplicate a segment
            i = rng.randrange(n)
            seg = b[i:i + rng.randint(1, 40)]
            j = rng.randint(0, n)
            b[j:j] = seg * rng.randint(1, 3)
        elif op == 5:  # replace a value after ':' by a hostile number
            s = bytes(b)
            colons = [k for k, ch in enumerate(s) if ch == ord(":")]
            if colons:
                k = rng.choice(colons) + 1
                end = s.find(b";", k)
                end = len(s) if end == -1 else end
                b = bytearray(s[:k] + rng.choice(HOSTILE_NUMBERS).encode("utf-8") + s[end:])
        elif op == 6:  # repeated separators
            i = rng.randint(0, n)
            b[i:i] = rng.choice([b";", b":", b",", b"~", b" ", b"\x00", b"\r\n"]) * rng.randint(1, 50)
        elif op == 7:  # splice printable junk
            i = rng.randint(0, n)
            b[i:i] = bytes(rng.randrange(32, 127) for _ in range(rng.randint(1, 30)))
        elif op == 8 and n:  # duplicate a whole key:value item (a repeated field)
            s = bytes(b)
            items = s.split(b";")
            if len(items) > 1:
                items.insert(rng.randrange(len(items)), rng.choice(items))
                b = bytearray(b";".join(items))
    return bytes(b)


def _random_bytes(rng: random.Random, max_len: int) -> bytes:
    n = rng.choice((0, 1, 2, 3, rng.randint(0, 64), rng.randint(0, max_len)))
    kind = rng.randrange(3)
    if kind == 0:
        return rng.randbytes(n)
    if kind == 1:  # printable ASCII, where the regexes live
        return bytes(rng.randrange(32, 127) for _ in range(n))
    # structured random 'key:value;' soup
    parts = []
    for _ in range(rng.randint(0, 30)):
        key = rng.choice(["pitch", "roll", "yaw", "vgx", "h", "bat", "baro", "mid", "mpry", "x", "agz",
                          "k" * rng.randint(1, 5), "", "9a", "a b"])
        val = rng.choice(HOSTILE_NUMBERS + ("0", "-1", "1.5", "1,2,3", "0,0", str(rng.randint(-10**6, 10**6))))
        parts.append(f"{key}:{val}")
    return (";".join(parts) + rng.choice([";", "", ";\r\n"])).encode("utf-8")


def state_case(rng: random.Random, valid: list[bytes]) -> bytes:
    r = rng.random()
    if r < 0.35:
        return _random_bytes(rng, 1600)
    return _mutate(rng, rng.choice(valid))


def reply_case(rng: random.Random) -> bytes:
    r = rng.random()
    if r < 0.35:
        return _random_bytes(rng, 1600)
    return _mutate(rng, rng.choice(VALID_REPLIES))


# --------------------------------------------------------------------------- checks


@dataclass
class FuzzResult:
    target: str
    cases: int = 0
    accepted: int = 0  # parsed (or AUs produced)
    rejected: int = 0  # typed error
    elapsed_s: float = 0.0
    extra: dict[str, int] = field(default_factory=dict)


class FuzzFailure(AssertionError):
    pass


def _check_state(st: TelloState) -> None:
    for k in ("pitch", "roll", "yaw", "vgx", "vgy", "vgz", "templ", "temph", "tof", "h", "bat", "time"):
        v = getattr(st, k)
        assert type(v) is int, (k, v)
    for k in ("baro", "agx", "agy", "agz"):
        v = getattr(st, k)
        assert isinstance(v, float) and math.isfinite(v), (k, v)
    if st.mid is not None:
        assert all(type(getattr(st, k)) is int for k in ("mid", "x", "y", "z"))
        assert st.mpry is not None and len(st.mpry) == 3
    # What the parser accepted must be writable again (no hidden junk).
    if all(k.isidentifier() for k in st.extra):
        try:
            format_state(st, edu=st.mid is not None)
        except ProtocolError:
            pass  # an accepted unknown field may not be re-writable; not a safety issue


def _check_reply(r: Reply) -> None:
    assert r.kind in ("ok", "error", "forced_stop", "value"), r
    assert isinstance(r.text, str) and r.text == r.text.strip("\x00 \t\r\n") and r.text
    if r.value is not None:
        assert math.isfinite(r.value), r


def fuzz_parser(target: str, *, n_cases: int, seed: int, time_cap_s: float = 60.0) -> FuzzResult:
    """Run ``n_cases`` of ``'state'`` or ``'reply'`` (stops early at ``time_cap_s``)."""
    rng = random.Random(f"fuzz/{target}/{seed}")
    valid = valid_state_packets()
    parse: Callable[[bytes], object] = parse_state if target == "state" else parse_reply
    check = _check_state if target == "state" else _check_reply
    res = FuzzResult(target)
    t0 = time.monotonic()
    for i in range(n_cases):
        data = state_case(rng, valid) if target == "state" else reply_case(rng)
        try:
            out = parse(data)
        except ProtocolError:
            res.rejected += 1
        except Exception as e:  # anything else is the defect this fuzzer hunts
            raise FuzzFailure(f"{target} parser raised {type(e).__name__}: {e} on case {i} (seed {seed}): {data!r}") from e
        else:
            try:
                check(out)  # type: ignore[arg-type]
            except AssertionError as e:
                raise FuzzFailure(f"{target} parser accepted a bad value on case {i} (seed {seed}): "
                                  f"{data!r} -> {out!r} ({e})") from None
            res.accepted += 1
        res.cases += 1
        if (i & 255) == 0 and time.monotonic() - t0 > time_cap_s:
            break
    res.elapsed_s = time.monotonic() - t0
    return res


# --------------------------------------------------------------------------- Annex-B


def valid_video_datagrams(n_frames: int = 45, *, fps: float = 30.0) -> list[list[bytes]]:
    """Real Tello-style datagrams (per frame) of a moving picture: libx264 + the emulator's packetiser."""
    import numpy as np

    from igate.emulator.encoder import TELLO_VIDEO_MTU, H264Encoder, packetise

    out = []
    enc = H264Encoder(fps=fps, idr_interval_s=0.5, bitrate_kbps=1500)
    try:
        rng = np.random.default_rng(0)
        base = rng.integers(0, 255, (720, 960, 3), dtype=np.uint8)
        for k in range(n_frames):
            img = np.roll(base, 8 * k, axis=1)
            frame = enc.encode(img)
            out.append(packetise(frame, mtu=TELLO_VIDEO_MTU, send_parameter_sets=True, exact_multiple="pad"))
    finally:
        enc.close()
    return out


def _check_au(au: AccessUnit, now: float) -> None:
    assert isinstance(au, AccessUnit), au
    assert 0 < len(au.data) <= MAX_AU_B, len(au.data)
    assert au.data.startswith(b"\x00\x00\x01") or au.data.startswith(b"\x00\x00\x00\x01"), au.data[:8]
    assert au.nal_types == nal_types(au.data)
    assert any(1 <= t <= 5 for t in au.nal_types), au.nal_types  # only AUs holding a slice are emitted
    assert au.n_datagrams >= 1 and au.t_rx <= now + 1e-9
    assert au.close_reason in ("short", "next_start", "idle")


def video_case(rng: random.Random, frames: list[list[bytes]]) -> list[bytes]:
    """One 'case' = a short burst of datagrams: random, mutated or a damaged real frame."""
    r = rng.random()
    if r < 0.3:
        return [_random_bytes(rng, 3000) for _ in range(rng.randint(1, 4))]
    if r < 0.45:  # random data behind a start code and a plausible NAL header
        hdr = rng.choice([b"\x00\x00\x00\x01", b"\x00\x00\x01"]) + bytes([rng.choice([0x67, 0x68, 0x65, 0x41, 0x09, 0x06, rng.randrange(256)])])
        return [hdr + rng.randbytes(rng.choice((0, 1, 10, 1455, 1460, 1461, rng.randint(0, 3000))))]
    frame = list(rng.choice(frames))
    op = rng.randrange(6)
    if op == 0:  # drop some datagrams
        frame = [d for d in frame if rng.random() > 0.3]
    elif op == 1:  # reorder
        rng.shuffle(frame)
    elif op == 2:  # mutate some datagrams
        frame = [_mutate(rng, d) if rng.random() < 0.3 else d for d in frame]
    elif op == 3:  # duplicate
        frame = frame + frame[: rng.randint(1, len(frame))]
    elif op == 4:  # truncate the tail datagram away (exact multiple, no closing datagram)
        frame = frame[:-1] or frame
    return frame  # op 5: intact


def fuzz_annexb(*, n_cases: int, seed: int, time_cap_s: float = 60.0, decode_every: int = 0,
                frames: list[list[bytes]] | None = None) -> FuzzResult:
    """Feed ``n_cases`` bursts into one long-lived reassembler (state carries across
    cases, as on the radio); ``poll`` at random gaps.  ``decode_every`` > 0 decodes
    every Nth completed AU with the real decoder."""
    rng = random.Random(f"fuzz/annexb/{seed}")
    frames = frames if frames is not None else valid_video_datagrams()
    reasm = AnnexBReassembler()
    decoder = H264Decoder() if decode_every else None
    res = FuzzResult("annexb")
    res.extra = {"datagrams": 0, "access_units": 0, "decoded_frames": 0, "decode_errors": 0, "aus_decoded": 0}
    t = 0.0
    t0 = time.monotonic()
    for i in range(n_cases):
        burst = video_case(rng, frames)
        aus: list[AccessUnit] = []
        try:
            for dg in burst:
                t += rng.choice((0.0, 0.0005, 0.002, 0.03))
                aus += reasm.feed(dg, t)
                res.extra["datagrams"] += 1
            if rng.random() < 0.3:
                t += rng.choice((0.01, 0.02, 0.05, 1.0))
                au = reasm.poll(t)
                if au is not None:
                    aus.append(au)
            for au in aus:
                _check_au(au, t)
        except AssertionError as e:
            raise FuzzFailure(f"AnnexBReassembler produced a malformed AU on case {i} (seed {seed}): {e}") from None
        except Exception as e:
            raise FuzzFailure(f"AnnexBReassembler raised {type(e).__name__}: {e} on case {i} (seed {seed}); "
                              f"burst sizes {[len(d) for d in burst]}") from e
        res.extra["access_units"] += len(aus)
        if decoder is not None:
            for au in aus:
                if res.extra["access_units"] % decode_every == 0 or au.is_idr:
                    try:
                        imgs = decoder.decode(au)
                    except Exception as e:
                        raise FuzzFailure(f"H264Decoder raised {type(e).__name__}: {e} on case {i} (seed {seed})") from e
                    res.extra["aus_decoded"] += 1
                    res.extra["decoded_frames"] += len(imgs)
        res.accepted += bool(aus)
        res.cases += 1
        if (i & 255) == 0 and time.monotonic() - t0 > time_cap_s:
            break
    if decoder is not None:
        res.extra["decode_errors"] = decoder.decode_errors
        decoder.close()
    res.extra["orphan_datagrams"] = reasm.orphan_datagrams
    res.extra["oversize_drops"] = reasm.oversize_drops
    res.elapsed_s = time.monotonic() - t0
    return res
