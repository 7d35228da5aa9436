"""The Tello SDK 2.0 / EDU wire format, pure (no sockets, no clock).

Both sides of the link use this module: the host link (``igate.drone.link``)
formats commands and parses replies and state; the emulator
(``igate.emulator``) parses commands and formats state.  Facts and sources:
the team's Tello protocol notes (SDK 2.0 guide, client code; sections 1 and 2).

Contract
--------
* Everything malformed raises :class:`ProtocolError` (a ``ValueError``) whose
  message names the offending input and what was expected.  Nothing else
  escapes ``parse_reply`` / ``parse_state`` for any ``bytes`` input (property
  tested with Hypothesis).
* ``format_command`` and ``parse_command`` apply the same grammar and range
  checks, so ``parse_command(format_command(n, *a)) == Command(n, a)``.
  Two subclasses let the emulator answer like the drone:
  :class:`UnknownCommandError` (no such command / wrong arity / bad token)
  and :class:`CommandRangeError` (well-formed but a number out of range).
  An ``rc`` value out of range is checked by the one RC range check
  (:func:`igate.vocab.check_rc_axis`) and raises :class:`RcWireRangeError`, which
  is both a :class:`CommandRangeError` and the one RC error type,
  :class:`igate.vocab.RcRangeError`.
* ``format_state`` writes exactly the real drone's text: ``%d`` for ints,
  ``%.2f`` for ``baro`` and ``agx/agy/agz``, ``;`` after every field and a
  trailing ``\\r\\n``.  ``parse_state(format_state(s, edu=...))`` returns
  ``s`` for every state whose floats are multiples of 0.01.

Units on the wire (SDK 2.0 guide; notes section 2): distances in commands
cm, angles deg, speeds cm/s; state ``tof``/``h`` cm, ``baro`` m (float),
``bat`` %, ``time`` motor-on seconds, ``templ``/``temph`` deg C,
``agx/agy/agz`` 0.001 g (``agz`` about -1000 at rest), ``vgx/vgy/vgz`` speed
(units undocumented; our emulator sends dm/s, see ``igate.emulator.flight``).
"""

from __future__ import annotations

import math
import numbers
import re
from dataclasses import dataclass, field
from typing import Any

from igate.vocab import RC_AXES, RcRangeError, check_rc_axis

__all__ = [
    "ProtocolError",
    "UnknownCommandError",
    "CommandRangeError",
    "RcWireRangeError",
    "Command",
    "format_command",
    "parse_command",
    "Reply",
    "parse_reply",
    "TelloState",
    "parse_state",
    "format_state",
    "is_motion",
    "is_idempotent",
    "is_read",
    "expects_reply",
    "known_commands",
    "STATE_FIELDS_SDK13",
    "STATE_FIELDS_EDU_PREFIX",
    "MAX_DATAGRAM_BYTES",
]

# A command or reply is one short ASCII datagram; the longest legal command
# (`curve` with seven 4-char numbers and a mid) is < 60 bytes.  State strings
# are ~170 bytes.  Anything larger than this is not Tello text.
MAX_DATAGRAM_BYTES = 2048


class ProtocolError(ValueError):
    """Malformed wire data or an invalid command (names the input and the expectation)."""


class UnknownCommandError(ProtocolError):
    """Not a command of the SDK grammar (unknown name, wrong argument count or token)."""


class CommandRangeError(ProtocolError):
    """A well-formed command with an argument outside the SDK's range."""


class RcWireRangeError(CommandRangeError, RcRangeError):
    """An ``rc`` value outside -100..100: the one RC error type (``igate.vocab.RcRangeError``),
    raised on the wire as a :class:`CommandRangeError` so the grammar's contract holds (every
    malformed command is a :class:`ProtocolError`; the emulator answers a range error like the drone)."""


def _show(value: Any, limit: int = 80) -> str:
    """repr() truncated, so error messages stay readable for big garbage inputs."""
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


# --------------------------------------------------------------------------- grammar

_INT_RE = re.compile(r"^[+-]?\d+$")
_FLOAT_RE = re.compile(r"^[+-]?(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][+-]?\d+)?$")
_TOKEN_RE = re.compile(r"^[!-~]+$")  # printable ASCII, no space


@dataclass(frozen=True)
class _Int:
    lo: int
    hi: int
    what: str

    def check(self, cmd: str, value: Any) -> int:
        # numbers.Integral admits numpy integers; bool is refused (True is not a distance).
        if isinstance(value, bool) or not isinstance(value, numbers.Integral):
            if isinstance(value, str) and _INT_RE.match(value):
                value = int(value)
            else:
                raise UnknownCommandError(
                    f"{cmd}: {self.what} must be an integer {self.lo}..{self.hi}, got {_show(value)}"
                )
        if not self.lo <= value <= self.hi:
            raise CommandRangeError(
                f"{cmd}: {self.what} must be in {self.lo}..{self.hi}, got {value}"
            )
        return int(value)


@dataclass(frozen=True)
class _Choice:
    choices: tuple[str, ...]
    what: str

    def check(self, cmd: str, value: Any) -> str:
        if not isinstance(value, str) or value not in self.choices:
            raise UnknownCommandError(
                f"{cmd}: {self.what} must be one of {'|'.join(self.choices)}, got {_show(value)}"
            )
        return value


@dataclass(frozen=True)
class _Word:
    """A free token without whitespace (SSIDs, passwords): 1..32 printable ASCII."""

    what: str

    def check(self, cmd: str, value: Any) -> str:
        if not isinstance(value, str) or not (1 <= len(value) <= 32) or not _TOKEN_RE.match(value):
            raise UnknownCommandError(
                f"{cmd}: {self.what} must be 1-32 printable ASCII characters without spaces, "
                f"got {_show(value)}"
            )
        return value


_CM = _Int(20, 500, "distance (cm)")
_DEG = _Int(1, 360, "angle (deg)")
_XYZ = _Int(-500, 500, "coordinate (cm)")
_GO_SPEED = _Int(10, 100, "speed (cm/s)")
_CURVE_SPEED = _Int(10, 60, "speed (cm/s)")


@dataclass(frozen=True)
class _RcAxis:
    """One ``rc`` argument: an integer token (the grammar), then the one RC range check."""

    axis: str  # roll / pitch / throttle / yaw: igate.vocab.RC_AXES

    def check(self, cmd: str, value: Any) -> int:
        if isinstance(value, str) and _INT_RE.match(value):
            value = int(value)
        # A float or bool is not an rc token (never truncated): a grammar error, as for any integer.
        if isinstance(value, bool) or not isinstance(value, numbers.Integral):
            raise UnknownCommandError(f"{cmd}: {self.axis} must be an integer token, got {_show(value)}")
        try:
            return check_rc_axis(self.axis, int(value), where=f"{cmd}: ")
        except RcRangeError as exc:
            raise RcWireRangeError(str(exc)) from None


_RC_ARGS = tuple(_RcAxis(axis) for axis, *_ in RC_AXES)  # the SDK order: rc a b c d
# Mission pads m1..m8; SDK 3.0 adds m-1 (nearest pad) and m-2 (the other camera).
_MID = _Choice(tuple(f"m{i}" for i in range(1, 9)) + ("m-1", "m-2"), "mission pad")
_PORT = _Int(1025, 65535, "port")

_NO_ARGS: tuple = ()

# name -> list of accepted argument layouts (first that matches in arity wins).
_GRAMMAR: dict[str, tuple[tuple[Any, ...], ...]] = {
    # Control (SDK 2.0)
    "command": (_NO_ARGS,),
    "takeoff": (_NO_ARGS,),
    "land": (_NO_ARGS,),
    "streamon": (_NO_ARGS,),
    "streamoff": (_NO_ARGS,),
    "emergency": (_NO_ARGS,),
    "stop": (_NO_ARGS,),
    "up": ((_CM,),),
    "down": ((_CM,),),
    "left": ((_CM,),),
    "right": ((_CM,),),
    "forward": ((_CM,),),
    "back": ((_CM,),),
    "cw": ((_DEG,),),
    "ccw": ((_DEG,),),
    "flip": ((_Choice(("l", "r", "f", "b"), "direction"),),),
    "go": ((_XYZ, _XYZ, _XYZ, _GO_SPEED), (_XYZ, _XYZ, _XYZ, _GO_SPEED, _MID)),
    "curve": (
        (_XYZ, _XYZ, _XYZ, _XYZ, _XYZ, _XYZ, _CURVE_SPEED),
        (_XYZ, _XYZ, _XYZ, _XYZ, _XYZ, _XYZ, _CURVE_SPEED, _MID),
    ),
    "jump": ((_XYZ, _XYZ, _XYZ, _GO_SPEED, _Int(0, 360, "yaw (deg)"), _MID, _MID),),
    # Set
    "speed": ((_Int(10, 100, "speed (cm/s)"),),),
    "rc": (_RC_ARGS,),
    "wifi": ((_Word("ssid"), _Word("password")),),
    "ap": ((_Word("ssid"), _Word("password")),),
    "mon": (_NO_ARGS,),
    "moff": (_NO_ARGS,),
    "mdirection": ((_Int(0, 2, "direction (0 down, 1 forward, 2 both)"),),),
    # SDK 3.0 extras djitellopy sends (notes section 1)
    "keepalive": (_NO_ARGS,),
    "motoron": (_NO_ARGS,),
    "motoroff": (_NO_ARGS,),
    "throwfly": (_NO_ARGS,),
    "reboot": (_NO_ARGS,),
    "setbitrate": ((_Int(0, 5, "bitrate code"),),),
    "setresolution": ((_Choice(("low", "high"), "resolution"),),),
    "setfps": ((_Choice(("low", "middle", "high"), "fps"),),),
    "downvision": ((_Int(0, 1, "camera"),),),
    "port": ((_PORT, _PORT),),
}

# Reads (SDK 2.0 ones answered bare, SDK 1.3 ones answered with units).
_READS = (
    "speed?", "battery?", "time?", "wifi?", "sdk?", "sn?", "active?",
    "height?", "temp?", "attitude?", "baro?", "acceleration?", "tof?",
)
for _r in _READS:
    _GRAMMAR[_r] = (_NO_ARGS,)

# Commands whose reply comes when a manoeuvre ends; a lost reply must never
# lead to a blind re-send (a duplicate move).  `rc` is not here: it has no
# reply at all and is streamed, never retried.
_MOTION = frozenset(
    {"takeoff", "land", "up", "down", "left", "right", "forward", "back", "cw", "ccw",
     "flip", "go", "curve", "jump", "throwfly"}
)
# Safe to re-send when the reply is lost: repeating them changes nothing.
_IDEMPOTENT = frozenset({"command", "streamon", "streamoff"}) | frozenset(_READS)


def known_commands() -> tuple[str, ...]:
    """All command names of the grammar (including reads such as ``battery?``)."""
    return tuple(_GRAMMAR)


def _require_known(name: Any) -> str:
    if not isinstance(name, str) or name not in _GRAMMAR:
        raise UnknownCommandError(
            f"unknown Tello command {_show(name)}; expected one of the SDK 2.0 names "
            f"(e.g. 'takeoff', 'rc', 'battery?')"
        )
    return name


def is_motion(cmd_name: str) -> bool:
    """True for commands that start a manoeuvre whose ``ok`` arrives at its end.

    The link never re-sends these blindly; completion of a lost reply is decided
    from telemetry.  ``rc`` is False (no reply, streamed), as are ``stop`` and
    ``emergency``.
    """
    return _require_known(cmd_name) in _MOTION


def is_idempotent(cmd_name: str) -> bool:
    """True for commands safe to retry after a lost reply: command, streamon, streamoff, reads."""
    return _require_known(cmd_name) in _IDEMPOTENT


def is_read(cmd_name: str) -> bool:
    """True for read queries (names ending in ``?``)."""
    return _require_known(cmd_name).endswith("?")


def expects_reply(cmd_name: str) -> bool:
    """Whether a sender should wait for a reply.

    False for ``rc`` (the drone never answers it: tello_ros errata) and for
    ``emergency`` (the EDU often does not answer, and an emergency stop must
    never block on one).  True for everything else.
    """
    return _require_known(cmd_name) not in ("rc", "emergency")


@dataclass(frozen=True)
class Command:
    """A parsed command: ``name`` as on the wire and typed ``args`` (ints or str tokens)."""

    name: str
    args: tuple[Any, ...] = ()

    @property
    def text(self) -> str:
        """The wire text (``format_command(name, *args)``)."""
        return format_command(self.name, *self.args)

    @property
    def motion(self) -> bool:
        return self.name in _MOTION

    @property
    def read(self) -> bool:
        return self.name.endswith("?")


def _check_args(name: str, args: tuple[Any, ...]) -> tuple[Any, ...]:
    layouts = _GRAMMAR[name]
    for layout in layouts:
        if len(layout) == len(args):
            checked = tuple(spec.check(name, a) for spec, a in zip(layout, args))
            _check_geometry(name, checked)
            return checked
    arities = " or ".join(str(len(lay)) for lay in layouts)
    raise UnknownCommandError(
        f"{name}: expected {arities} argument(s), got {len(args)}: {_show(args)}"
    )


def _all_small(x: int, y: int, z: int) -> bool:
    # SDK 2.0: "x, y and z can't be between -20 and 20 at the same time".
    return -20 <= x <= 20 and -20 <= y <= 20 and -20 <= z <= 20


def _check_geometry(name: str, a: tuple[Any, ...]) -> None:
    if name in ("go", "jump") and _all_small(a[0], a[1], a[2]):
        raise CommandRangeError(
            f"{name}: x, y, z = {a[0]}, {a[1]}, {a[2]} are all within -20..20 cm; "
            f"at least one must be outside"
        )
    if name == "curve":
        p1, p2 = a[0:3], a[3:6]
        if _all_small(*p1) or _all_small(*p2):
            raise CommandRangeError(
                f"curve: each point must have a coordinate outside -20..20 cm, got {p1} and {p2}"
            )
        radius_m = _circumradius_cm((0, 0, 0), p1, p2) / 100.0
        # SDK 2.0: "the arc radius must be within 0.5-10 m" (collinear -> infinite).
        if not 0.5 <= radius_m <= 10.0:
            raise CommandRangeError(
                f"curve: arc radius through start, {p1} and {p2} is "
                f"{'infinite' if math.isinf(radius_m) else f'{radius_m:.2f} m'}; expected 0.5-10 m"
            )


def _circumradius_cm(p0: tuple, p1: tuple, p2: tuple) -> float:
    a = [p1[i] - p0[i] for i in range(3)]
    b = [p2[i] - p0[i] for i in range(3)]
    c = [p2[i] - p1[i] for i in range(3)]
    cross = (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])
    cross_norm = math.sqrt(sum(v * v for v in cross))
    if cross_norm == 0:
        return math.inf
    norm = lambda v: math.sqrt(sum(x * x for x in v))  # noqa: E731
    return norm(a) * norm(b) * norm(c) / (2.0 * cross_norm)


def format_command(name: str, *args: Any) -> str:
    """The wire text for one SDK command, range-checked.

    ``format_command("rc", 0, 30, 0, -13) == "rc 0 30 0 -13"``;
    ``format_command("battery?") == "battery?"``.  Integer arguments must be
    ``int`` (not float: the drone's grammar has no decimals, and silently
    truncating a setpoint hides bugs) or digit strings.  Raises
    :class:`UnknownCommandError` / :class:`CommandRangeError` (both
    :class:`ProtocolError`).
    """
    _require_known(name)
    checked = _check_args(name, tuple(args))
    return " ".join([name, *(str(a) for a in checked)])


def parse_command(text: str | bytes) -> Command:
    """Parse one command datagram (the emulator's side) with the same checks.

    Tolerates surrounding whitespace, ``\\r\\n`` and NUL padding; tokens are
    separated by single or repeated spaces.  Raises :class:`ProtocolError`.
    """
    if isinstance(text, (bytes, bytearray, memoryview)):
        raw = bytes(text)
        if len(raw) > MAX_DATAGRAM_BYTES:
            raise UnknownCommandError(f"command datagram of {len(raw)} bytes; expected a short ASCII line")
        try:
            text = raw.decode("ascii")
        except UnicodeDecodeError:
            raise UnknownCommandError(
                f"command datagram {_show(raw)} is not ASCII text; expected e.g. b'takeoff'"
            ) from None
    if not isinstance(text, str):
        raise UnknownCommandError(f"command must be str or bytes, got {type(text).__name__}")
    stripped = text.strip("\x00 \t\r\n")
    if not stripped or not all(" " <= ch <= "~" for ch in stripped):
        raise UnknownCommandError(
            f"command {_show(text)} is empty or has control characters; expected e.g. 'takeoff'"
        )
    name, *args = stripped.split()
    _require_known(name)
    return Command(name, _check_args(name, tuple(args)))


# --------------------------------------------------------------------------- replies

_VALUE_RE = re.compile(
    r"^(?P<lo>[+-]?\d+(?:\.\d+)?)(?:~(?P<hi>[+-]?\d+(?:\.\d+)?))?(?P<unit>[A-Za-z]{0,3})$"
)
_FIELDS_RE = re.compile(
    r"^[a-z][a-z0-9_]*:[+-]?\d+(?:\.\d+)?(?:;[a-z][a-z0-9_]*:[+-]?\d+(?:\.\d+)?)*;?$"
)
_BARE_TOKEN_RE = re.compile(r"^[A-Za-z0-9_.\-]{1,64}$")


@dataclass(frozen=True)
class Reply:
    """One parsed reply datagram.

    kind:
      ``'ok'`` (also ``'matrix ok'``-style EXT acks ending in `` ok``),
      ``'error'`` (``error``, ``error Motor stop``, ``out of range``,
      ``unknown command: ...``), ``'forced_stop'`` (``forced stop``, sent out of
      sequence after ``stop``), or ``'value'`` (a read's answer).
    text: the reply with NUL / whitespace padding removed.
    value: the number, if the reply carries one (``87`` -> 87.0, ``15dm`` ->
      15.0, ``100.0`` -> 100.0); for a range ``85~88C`` the midpoint 86.5.
    unit: the unit suffix (``'dm'``, ``'s'``, ``'C'``, ``'mm'``) or None.
    range: ``(lo, hi)`` for ``lo~hi`` replies, else None.
    fields: key -> float for ``pitch:0;roll:-1;yaw:0;``-style replies, else None.
    A value reply without a number (a serial such as ``0TQDG7BEDB0E9P``) has
    ``value is None`` and the token in ``text``.
    """

    kind: str
    text: str
    value: float | None = None
    unit: str | None = None
    range: tuple[float, float] | None = None
    fields: dict[str, float] | None = field(default=None, hash=False)

    @property
    def ok(self) -> bool:
        return self.kind == "ok"

    @property
    def is_error(self) -> bool:
        return self.kind == "error"

    @property
    def message(self) -> str:
        """For errors, the detail after ``error`` (``'Motor stop'``); else the text."""
        if self.kind == "error" and self.text.lower().startswith("error"):
            return self.text[5:].strip()
        return self.text

    def int_value(self) -> int:
        """The value as an int (e.g. ``battery?`` -> 87); ProtocolError if none or not integral."""
        if self.value is None or not float(self.value).is_integer():
            raise ProtocolError(f"reply {self.text!r} has no integer value")
        return int(self.value)


def _decode_text(data: Any, what: str, example: str) -> str:
    if not isinstance(data, (bytes, bytearray, memoryview)):
        raise ProtocolError(f"{what} must be bytes, got {type(data).__name__}")
    raw = bytes(data)
    if len(raw) > MAX_DATAGRAM_BYTES:
        raise ProtocolError(f"{what} of {len(raw)} bytes is too long; expected {example}")
    try:
        text = raw.decode("ascii")
    except UnicodeDecodeError:
        # e.g. the 0xCC binary packet a freshly booted drone may send on 8889.
        raise ProtocolError(f"{what} {_show(raw)} is not ASCII text; expected {example}") from None
    # Real datagrams carry '\r\n' and sometimes NUL padding (notes section 1).
    text = text.strip("\x00 \t\r\n")
    if not text or not all(" " <= ch <= "~" for ch in text):
        raise ProtocolError(
            f"{what} {_show(raw)} is empty or has control characters; expected {example}"
        )
    return text


def parse_reply(data: bytes) -> Reply:
    """Parse a reply datagram from port 8889 (see :class:`Reply`).

    Binary or garbage input raises :class:`ProtocolError`; nothing else escapes.
    """
    text = _decode_text(data, "reply", "'ok', 'error ...' or a value such as '87' or '15dm'")
    low = text.lower()
    if low == "ok" or (low.endswith(" ok") and _BARE_TOKEN_RE.match(low[:-3])):
        return Reply("ok", text)
    if low == "forced stop":
        return Reply("forced_stop", text)
    if low == "error" or low.startswith("error ") or low == "out of range" or low.startswith(
        "unknown command"
    ):
        return Reply("error", text)
    m = _VALUE_RE.match(text)
    if m:
        lo = float(m.group("lo"))
        hi_s = m.group("hi")
        unit = m.group("unit") or None
        hi = float(hi_s) if hi_s is not None else lo
        if not (math.isfinite(lo) and math.isfinite(hi)):  # 309+ digits overflow float (found by fuzzing)
            raise ProtocolError(f"reply {_show(text)} has a number too large to be a Tello value")
        if hi_s is not None:
            return Reply("value", text, value=(lo + hi) / 2.0, unit=unit, range=(lo, hi))
        return Reply("value", text, value=lo, unit=unit)
    if _FIELDS_RE.match(text):
        parts = [p.split(":", 1) for p in text.rstrip(";").split(";")]
        fields = {k: float(v) for k, v in parts}
        if not all(math.isfinite(v) for v in fields.values()):
            raise ProtocolError(f"reply {_show(text)} has a number too large to be a Tello value")
        return Reply("value", text, fields=fields)
    if _BARE_TOKEN_RE.match(text):
        return Reply("value", text)
    raise ProtocolError(
        f"reply {_show(text)} is not a Tello reply; expected 'ok', 'error ...', 'forced stop' "
        f"or a value such as '87', '15dm', '85~88C'"
    )


# --------------------------------------------------------------------------- state

STATE_FIELDS_EDU_PREFIX = ("mid", "x", "y", "z", "mpry")
STATE_FIELDS_SDK13 = (
    "pitch", "roll", "yaw", "vgx", "vgy", "vgz", "templ", "temph", "tof", "h", "bat",
    "baro", "time", "agx", "agy", "agz",
)
_FLOAT_FIELDS = frozenset({"baro", "agx", "agy", "agz"})
_KNOWN_FIELDS = frozenset(STATE_FIELDS_EDU_PREFIX + STATE_FIELDS_SDK13)
_KEY_RE = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")


@dataclass(frozen=True, kw_only=True)
class TelloState:
    """One telemetry packet.

    The EDU prefix (mid, x, y, z, mpry) is None in the SDK 1.3 16-field form.
    Units: pitch/roll/yaw deg (signed); vg* speed; templ/temph deg C; tof/h cm;
    bat %; baro m; time motor-on s; ag* 0.001 g.  Unknown fields are kept as
    strings in ``extra`` (in wire order).
    """

    mid: int | None = None
    x: int | None = None
    y: int | None = None
    z: int | None = None
    mpry: tuple[int, int, int] | None = None
    pitch: int
    roll: int
    yaw: int
    vgx: int
    vgy: int
    vgz: int
    templ: int
    temph: int
    tof: int
    h: int
    bat: int
    baro: float
    time: int
    agx: float
    agy: float
    agz: float
    extra: dict[str, str] = field(default_factory=dict, hash=False)

    @property
    def edu(self) -> bool:
        """True when the EDU mission-pad prefix is present."""
        return self.mid is not None

    @property
    def baro_cm(self) -> float:
        return self.baro * 100.0


def _parse_int(key: str, value: str) -> int:
    if not _INT_RE.match(value):
        raise ProtocolError(f"state field {key}:{_show(value)} is not an integer")
    return int(value)


def _parse_float(key: str, value: str) -> float:
    if not _FLOAT_RE.match(value):
        raise ProtocolError(f"state field {key}:{_show(value)} is not a number")
    out = float(value)
    if not math.isfinite(out):
        raise ProtocolError(f"state field {key}:{_show(value)} is not finite")
    return out


def parse_state(data: bytes) -> TelloState:
    """Parse one state datagram (port 8890), SDK 1.3 or EDU form, any field order.

    Tolerates ``\\r\\n`` and NUL padding and unknown ``key:value`` fields (kept
    in ``extra``).  The 16 SDK 1.3 fields are required; the EDU prefix is all
    or nothing.  Raises :class:`ProtocolError` for anything else.
    """
    text = _decode_text(data, "state", "'pitch:0;roll:0;...;agz:-1000.00;'")
    items = text.split(";")
    if items and items[-1] == "":
        items.pop()
    values: dict[str, str] = {}
    extra: dict[str, str] = {}
    for item in items:
        key, sep, value = item.partition(":")
        key = key.strip()
        value = value.strip()
        if not sep or not _KEY_RE.match(key):
            raise ProtocolError(f"state item {_show(item)} is not 'key:value'")
        if key in values or key in extra:
            raise ProtocolError(f"state field {key!r} appears twice")
        (values if key in _KNOWN_FIELDS else extra)[key] = value
    missing = [k for k in STATE_FIELDS_SDK13 if k not in values]
    if missing:
        raise ProtocolError(f"state {_show(text)} lacks required field(s) {', '.join(missing)}")
    present_prefix = [k for k in STATE_FIELDS_EDU_PREFIX if k in values]
    if present_prefix and len(present_prefix) != len(STATE_FIELDS_EDU_PREFIX):
        lacking = [k for k in STATE_FIELDS_EDU_PREFIX if k not in values]
        raise ProtocolError(
            f"state has a partial EDU prefix: lacks {', '.join(lacking)} (expected all of mid;x;y;z;mpry or none)"
        )
    kw: dict[str, Any] = {}
    for key in STATE_FIELDS_SDK13:
        kw[key] = (_parse_float if key in _FLOAT_FIELDS else _parse_int)(key, values[key])
    if present_prefix:
        for key in ("mid", "x", "y", "z"):
            kw[key] = _parse_int(key, values[key])
        parts = values["mpry"].split(",")
        if len(parts) != 3:
            raise ProtocolError(f"state field mpry:{_show(values['mpry'])} is not 'pitch,roll,yaw'")
        kw["mpry"] = tuple(_parse_int("mpry", p.strip()) for p in parts)
    return TelloState(**kw, extra=extra)


def format_state(state: TelloState, *, edu: bool = True) -> bytes:
    """The exact wire bytes of a state packet, as the real drone sends them.

    ``edu=True`` writes the ``mid:..;x:..;y:..;z:..;mpry:a,b,c;`` prefix
    (ProtocolError if the state has none); ``edu=False`` the SDK 1.3 16-field
    form.  Extra fields follow the standard ones.
    """
    if not isinstance(state, TelloState):
        raise ProtocolError(f"format_state needs a TelloState, got {type(state).__name__}")
    parts: list[str] = []
    if edu:
        if state.mid is None or state.x is None or state.y is None or state.z is None or state.mpry is None:
            raise ProtocolError("format_state(edu=True): the state has no mid/x/y/z/mpry prefix")
        mp = state.mpry
        parts += [
            f"mid:{int(state.mid):d}", f"x:{int(state.x):d}", f"y:{int(state.y):d}",
            f"z:{int(state.z):d}", f"mpry:{int(mp[0]):d},{int(mp[1]):d},{int(mp[2]):d}",
        ]
    for key in STATE_FIELDS_SDK13:
        v = getattr(state, key)
        if key in _FLOAT_FIELDS:
            if not math.isfinite(v):
                raise ProtocolError(f"format_state: {key}={v!r} is not finite")
            parts.append(f"{key}:{v:.2f}")
        else:
            parts.append(f"{key}:{int(v):d}")
    for key, v in state.extra.items():
        if key in _KNOWN_FIELDS or not _KEY_RE.match(key) or not _TOKEN_RE.match(str(v)) or ";" in str(v):
            raise ProtocolError(f"format_state: extra field {key!r}:{v!r} cannot be written")
        parts.append(f"{key}:{v}")
    return (";".join(parts) + ";\r\n").encode("ascii")

