"""Bad input, fuzzed: the state parser, the reply parser and the Annex-B reassembler
on arbitrary bytes (>= 20,000 seeded cases each, capped at 60 s each).

The only acceptable outcomes are a parsed value that passes the type checks, or
the typed ``ProtocolError`` (the reassembler has no error: nothing may escape it).
The generator and its checks are in ``faults_fuzzing.py``; ``bench/soak.py --fuzz``
runs >= 100,000 cases per target.
"""

from __future__ import annotations

import logging

import pytest

from faults_fuzzing import fuzz_annexb, fuzz_parser, state_case, valid_state_packets, valid_video_datagrams

CI_CASES = 20_000
CAP_S = 60.0


@pytest.fixture(scope="module")
def video_frames():
    return valid_video_datagrams()


@pytest.mark.parametrize("target", ["state", "reply"])
def test_parser_fuzz_only_typed_errors(target: str) -> None:
    res = fuzz_parser(target, n_cases=CI_CASES, seed=11, time_cap_s=CAP_S)
    # every case ran within the cap (a hang or a quadratic regex would stop short)
    assert res.cases == CI_CASES, f"only {res.cases} cases in {res.elapsed_s:.1f} s"
    # the generator is not degenerate: both outcomes occur in bulk
    assert res.rejected >= 1000 and res.accepted >= 200, res


def test_annexb_fuzz_never_raises_and_emits_wellformed_units(video_frames) -> None:
    res = fuzz_annexb(n_cases=CI_CASES, seed=11, time_cap_s=CAP_S, decode_every=25, frames=video_frames)
    assert res.cases == CI_CASES, f"only {res.cases} cases in {res.elapsed_s:.1f} s"
    e = res.extra
    # real frames still come out of the damage, and the decoder saw (and survived) bad ones
    assert e["access_units"] >= 5000 and e["decoded_frames"] >= 200 and e["decode_errors"] >= 1, e
    assert e["orphan_datagrams"] >= 1000, e


def test_reply_overflowing_number_is_a_typed_error() -> None:
    """Found by this fuzzer: a 400-digit reply parsed to value=inf; now a ProtocolError."""
    from igate.drone.protocol import ProtocolError, parse_reply

    for bad in (b"9" * 400, b"9" * 400 + b"~1C", b"agx:" + b"9" * 400 + b";"):
        with pytest.raises(ProtocolError, match="too large"):
            parse_reply(bad)
    assert parse_reply(b"9" * 300).value == pytest.approx(float("9" * 300))


def test_state_listener_counts_every_bad_packet_and_never_raises(caplog) -> None:
    """The runtime path: StateListener.process on fuzzed datagrams (no socket)."""
    import random

    from igate.drone.protocol import ProtocolError, parse_state
    from igate.drone.state import StateListener

    caplog.set_level(logging.ERROR)
    rng = random.Random(5)
    valid = valid_state_packets()
    sl = StateListener(local_ip="127.0.0.1", port=0)
    bad = good = 0
    for i in range(3000):
        data = state_case(rng, valid)
        try:
            parse_state(data)
            good += 1
        except ProtocolError:
            bad += 1
        sl.process(data, float(i))
    assert (sl.parse_errors, sl.packets) == (bad, good)
    assert good >= 20
