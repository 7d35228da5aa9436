"""Wire-protocol tests: grammar, ranges, replies, state round trips and fuzzing."""

from __future__ import annotations

import dataclasses

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from igate.drone.protocol import (
    STATE_FIELDS_SDK13,
    Command,
    CommandRangeError,
    ProtocolError,
    TelloState,
    UnknownCommandError,
    expects_reply,
    format_command,
    format_state,
    is_idempotent,
    is_motion,
    is_read,
    known_commands,
    parse_command,
    parse_reply,
    parse_state,
)

# A real EDU capture (fw 02.04.69.03, tello_ros state_socket.cpp), notes section 2.
REAL_EDU = (
    b"mid:-1;x:0;y:0;z:0;mpry:0,0,0;pitch:0;roll:5;yaw:0;vgx:0;vgy:0;vgz:0;templ:44;temph:47;"
    b"tof:10;h:0;bat:100;baro:17.84;time:0;agx:10.00;agy:-98.00;agz:-988.00;"
)
REAL_SDK13 = (
    b"pitch:1;roll:-2;yaw:-84;vgx:0;vgy:0;vgz:0;templ:60;temph:63;tof:85;h:80;bat:87;"
    b"baro:-12.34;time:11;agx:-5.00;agy:7.00;agz:-999.00;\r\n"
)


# ----------------------------------------------------------------- commands


@pytest.mark.parametrize(
    "name,args,text",
    [
        ("command", (), "command"),
        ("takeoff", (), "takeoff"),
        ("emergency", (), "emergency"),
        ("up", (20,), "up 20"),
        ("back", (500,), "back 500"),
        ("cw", (1,), "cw 1"),
        ("ccw", (360,), "ccw 360"),
        ("flip", ("b",), "flip b"),
        ("go", (30, 0, 0, 10), "go 30 0 0 10"),
        ("go", (-500, 500, 21, 100, "m3"), "go -500 500 21 100 m3"),
        ("curve", (100, 100, 0, 200, 0, 0, 30), "curve 100 100 0 200 0 0 30"),
        ("speed", (100,), "speed 100"),
        ("rc", (0, 30, 0, -13), "rc 0 30 0 -13"),
        ("rc", (-100, 100, -100, 100), "rc -100 100 -100 100"),
        ("battery?", (), "battery?"),
        ("sdk?", (), "sdk?"),
        ("wifi", ("TELLO-1", "secret"), "wifi TELLO-1 secret"),
        ("mdirection", (2,), "mdirection 2"),
        ("setfps", ("middle",), "setfps middle"),
        ("port", (8890, 11111), "port 8890 11111"),
    ],
)
def test_format_and_parse_round_trip(name, args, text):
    assert format_command(name, *args) == text
    cmd = parse_command(text)
    assert cmd == Command(name, tuple(args))
    assert cmd.text == text


@pytest.mark.parametrize(
    "name,args",
    [
        ("up", (19,)),
        ("down", (501,)),
        ("cw", (0,)),
        ("ccw", (361,)),
        ("go", (20, -20, 20, 50)),  # all three within +-20 at once
        ("go", (30, 0, 0, 9)),
        ("go", (501, 0, 0, 50)),
        ("curve", (100, 100, 0, 200, 0, 0, 61)),  # curve speed 10-60
        ("curve", (50, 0, 0, 100, 0, 0, 30)),  # collinear: infinite radius
        ("curve", (25, 25, 0, 50, 0, 0, 30)),  # radius 0.25 m < 0.5 m
        ("speed", (9,)),
        ("speed", (101,)),
        ("rc", (0, 0, 0, 101)),
        ("rc", (-101, 0, 0, 0)),
        ("mdirection", (3,)),
        ("setbitrate", (6,)),
    ],
)
def test_range_errors(name, args):
    with pytest.raises(CommandRangeError) as err:
        format_command(name, *args)
    assert name in str(err.value)
    text = " ".join([name, *map(str, args)])
    with pytest.raises(CommandRangeError):
        parse_command(text)


@pytest.mark.parametrize(
    "name,args",
    [
        ("hover", ()),
        ("takeoff", (1,)),
        ("up", ()),
        ("rc", (0, 0, 0)),
        ("rc", (0.5, 0, 0, 0)),  # floats refused, never truncated
        ("rc", (True, 0, 0, 0)),
        ("flip", ("x",)),
        ("go", (30, 0, 0, 50, "m9")),
        ("setresolution", ("medium",)),
        ("wifi", ("has space", "pw")),
    ],
)
def test_grammar_errors(name, args):
    with pytest.raises(UnknownCommandError):
        format_command(name, *args)


@pytest.mark.parametrize(
    "data", [b"", b"\x00\x00", b"hover", b"up twenty", b"rc 1 2 3", b"\xcc\x58\x00\x7c", b"take\x01off", "takeoff\t\n"]
)
def test_parse_command_rejects_garbage(data):
    if data == "takeoff\t\n":  # whitespace padding is tolerated
        assert parse_command(data) == Command("takeoff")
        return
    with pytest.raises(ProtocolError):
        parse_command(data)


def test_numpy_integers_are_accepted():
    import numpy as np

    assert format_command("rc", np.int64(-5), np.int32(0), 0, np.int16(13)) == "rc -5 0 0 13"
    with pytest.raises(UnknownCommandError):
        format_command("rc", np.float64(1.0), 0, 0, 0)


def test_parse_command_tolerates_padding():
    assert parse_command(b"rc  0 0  0 5\r\n\x00") == Command("rc", (0, 0, 0, 5))


def test_classification():
    assert is_motion("takeoff") and is_motion("forward") and is_motion("go") and is_motion("cw")
    assert not is_motion("rc") and not is_motion("stop") and not is_motion("battery?")
    assert is_idempotent("command") and is_idempotent("streamon") and is_idempotent("streamoff")
    assert is_idempotent("battery?") and is_idempotent("tof?")
    assert not is_idempotent("takeoff") and not is_idempotent("land") and not is_idempotent("rc")
    assert not is_idempotent("emergency")
    assert not expects_reply("rc") and not expects_reply("emergency")
    assert expects_reply("takeoff") and expects_reply("battery?") and expects_reply("command")
    assert is_read("sn?") and not is_read("speed")
    # Every motion command is non-idempotent: the link must never retry them blindly.
    assert not any(is_motion(n) and is_idempotent(n) for n in known_commands())
    with pytest.raises(ProtocolError):
        is_motion("hover")


# ----------------------------------------------------------------- replies


@pytest.mark.parametrize(
    "data,kind,value,unit",
    [
        (b"ok", "ok", None, None),
        (b"ok\r\n", "ok", None, None),
        (b"OK\x00\x00\x00", "ok", None, None),
        (b"matrix ok", "ok", None, None),
        (b"error", "error", None, None),
        (b"error Motor stop", "error", None, None),
        (b"error No valid imu\r\n", "error", None, None),
        (b"out of range", "error", None, None),
        (b"unknown command: hover", "error", None, None),
        (b"forced stop", "forced_stop", None, None),
        (b"87\r\n", "value", 87.0, None),
        (b"100.0", "value", 100.0, None),
        (b"-102.865509", "value", -102.865509, None),
        (b"15dm", "value", 15.0, "dm"),
        (b"11s", "value", 11.0, "s"),
        (b"875mm", "value", 875.0, "mm"),
        (b"0TQDG7BEDB0E9P", "value", None, None),
    ],
)
def test_parse_reply(data, kind, value, unit):
    r = parse_reply(data)
    assert r.kind == kind
    assert r.value == (pytest.approx(value) if value is not None else None)
    assert r.unit == unit
    assert "\x00" not in r.text and not r.text.endswith("\n")


def test_reply_range_and_fields():
    r = parse_reply(b"85~88C")
    assert (r.kind, r.range, r.unit, r.value) == ("value", (85.0, 88.0), "C", 86.5)
    r = parse_reply(b"pitch:0;roll:-1;yaw:0;")
    assert r.fields == {"pitch": 0.0, "roll": -1.0, "yaw": 0.0}
    r = parse_reply(b"agx:-5.00;agy:7.00;agz:-999.00;")
    assert r.fields["agz"] == -999.0
    assert parse_reply(b"87").int_value() == 87
    with pytest.raises(ProtocolError):
        parse_reply(b"ok").int_value()
    assert parse_reply(b"error Motor stop").message == "Motor stop"


@pytest.mark.parametrize(
    "data",
    [b"", b"\r\n", b"\x00" * 8, b"\xcc\x58\x00\x7c\x68\x48\x00\x02", b"ok\x07", b"what is this?", "ok", b"x" * 5000],
)
def test_parse_reply_rejects(data):
    with pytest.raises(ProtocolError):
        parse_reply(data)


# ----------------------------------------------------------------- state


def test_parse_real_edu_state_and_exact_reformat():
    s = parse_state(REAL_EDU)
    assert (s.mid, s.x, s.y, s.z, s.mpry) == (-1, 0, 0, 0, (0, 0, 0))
    assert (s.roll, s.templ, s.temph, s.tof, s.h, s.bat) == (5, 44, 47, 10, 0, 100)
    assert s.baro == pytest.approx(17.84) and s.agz == -988.0 and s.edu
    assert format_state(s) == REAL_EDU + b"\r\n"


def test_parse_sdk13_state():
    s = parse_state(REAL_SDK13)
    assert s.mid is None and s.mpry is None and not s.edu
    assert (s.yaw, s.h, s.bat, s.time) == (-84, 80, 87, 11)
    assert format_state(s, edu=False) == REAL_SDK13
    with pytest.raises(ProtocolError):
        format_state(s, edu=True)


def test_state_any_order_padding_unknown_fields():
    items = REAL_EDU.decode().rstrip(";").split(";")
    shuffled = ";".join(reversed(items)) + ";mystery:7;\r\n\x00\x00"
    s = parse_state(shuffled.encode())
    assert s == dataclasses.replace(parse_state(REAL_EDU), extra={"mystery": "7"})
    assert s.extra == {"mystery": "7"}


@pytest.mark.parametrize(
    "mutate",
    [
        lambda t: t.replace(b"bat:100;", b""),  # missing required
        lambda t: t.replace(b"bat:100", b"bat:full"),  # not a number
        lambda t: t.replace(b"baro:17.84", b"baro:nan"),
        lambda t: t.replace(b"yaw:0", b"yaw:1_0"),
        lambda t: t.replace(b"mpry:0,0,0", b"mpry:0,0"),
        lambda t: t.replace(b"mid:-1;", b""),  # partial EDU prefix
        lambda t: t + b"bat:99;",  # duplicate
        lambda t: t.replace(b";", b","),
        lambda t: b"\xcc" + t,
    ],
)
def test_state_errors(mutate):
    with pytest.raises(ProtocolError):
        parse_state(mutate(REAL_EDU))


_i = st.integers(-10000, 10000)
_cents = st.integers(-200000, 200000).map(lambda c: c / 100)


@st.composite
def states(draw, edu: bool):
    kw = {k: draw(_cents if k in ("baro", "agx", "agy", "agz") else _i) for k in STATE_FIELDS_SDK13}
    if edu:
        kw.update(mid=draw(_i), x=draw(_i), y=draw(_i), z=draw(_i), mpry=(draw(_i), draw(_i), draw(_i)))
    extra = draw(
        st.dictionaries(
            st.from_regex(r"\Aq[a-z0-9_]{0,6}\Z"), st.from_regex(r"\A[0-9a-z.,-]{1,8}\Z"), max_size=2
        )
    )
    return TelloState(**kw, extra=extra)


@settings(max_examples=400, deadline=None)
@given(states(edu=True))
def test_format_parse_identity_edu(state):
    assert parse_state(format_state(state, edu=True)) == state


@settings(max_examples=300, deadline=None)
@given(states(edu=False))
def test_format_parse_identity_sdk13(state):
    assert parse_state(format_state(state, edu=False)) == state


def _only_protocol_errors(fn, data):
    try:
        fn(data)
    except ProtocolError:
        pass


@settings(max_examples=2000, deadline=None)
@given(st.binary(max_size=300))
def test_parse_state_fuzz_only_protocol_error(data):
    _only_protocol_errors(parse_state, data)


@settings(max_examples=2000, deadline=None)
@given(st.binary(max_size=120))
def test_parse_reply_fuzz_only_protocol_error(data):
    _only_protocol_errors(parse_reply, data)


@settings(max_examples=1000, deadline=None)
@given(st.text(alphabet=st.sampled_from(list("mid:xyzpr;,.-0123456789 \r\n\x00bat")), max_size=200))
def test_parse_state_structured_fuzz(text):
    # Near-miss inputs built from the state alphabet exercise the field parser, not just the decoder.
    _only_protocol_errors(parse_state, text.encode())


@settings(max_examples=1000, deadline=None)
@given(st.text(alphabet=st.sampled_from(list("okerrorf ~Cdm0123456789.-:;\r\n\x00")), max_size=40))
def test_parse_reply_structured_fuzz(text):
    _only_protocol_errors(parse_reply, text.encode())


@settings(max_examples=500, deadline=None)
@given(st.text(max_size=60))
def test_parse_command_fuzz_only_protocol_error(text):
    _only_protocol_errors(parse_command, text)
    _only_protocol_errors(parse_command, text.encode("utf-8"))


@settings(max_examples=300, deadline=None)
@given(st.tuples(*[st.integers(-150, 150)] * 4))
def test_rc_range_property(values):
    ok = all(-100 <= v <= 100 for v in values)
    if ok:
        assert parse_command(format_command("rc", *values)).args == values
    else:
        with pytest.raises(CommandRangeError):
            format_command("rc", *values)
