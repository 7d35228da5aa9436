"""Trial protocols run during a flight: the cued-hold protocol and scripted trials.

Both are timed **relative to arming** (``FlightSession.t_start``, the arbiter's
initial time) on the session's clock, and both write ``trials`` rows into the run.

**Cued holds** (``--protocol cued-holds``; the gesture evaluation's protocol, paper
§V-D): :func:`igate.analysis.gesture_eval.cued_hold_schedule` with the run seed —
six rounds, each of the classifier's classes once in random order (42 holds for 7
classes); per hold a cue, 5 s to form the gesture, then 6 s recorded.  Each hold is
one trial (kind ``cued_hold``, cue = the class, window = the recorded 6 s), written
when its cue is given.  Per-frame predictions are in ``frames`` already; the
protocol also keeps, for every frame inside a recorded window on which Hands ran,
(hold id, cue, prediction, hand detected, 21 landmarks) and writes them as
``holds.csv`` in the run directory — the hold-records CSV that ``igate eval gesture
--holds`` reads (:func:`igate.analysis.gesture_eval.load_hold_records`).  In flight
it needs ``--hover-lock``: a sustained directional command translates ~3.9 m in
6 s, so (as in the paper) the transmitted RC is held at zero.

**Scripted trials** (``--trials FILE``): a YAML list of mappings
``{id, kind, cue, start_s, end_s, expected}`` — ``expected`` a mode transition such
as ``HOVER->GESTURE`` (``*`` for any mode) or empty; all are written at arming
with absolute windows ``t_start + start_s .. t_start + end_s``, and the report and
audit judge them (validity from the airborne interval, pass if the transition
appears in the window).  A cue with a window shows on the overlay while active.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Sequence

from igate.errors import UserError
from igate.vocab import MODES

HOLDS_FILE = "holds.csv"
TRIAL_KINDS = ("flight", "ground", "webcam", "cued_hold")
_MODES = MODES + ("*",)  # a transition's end: a mode of the vocabulary, or any


class ProtocolError(UserError):
    """A trial script or protocol option that is not as specified."""


# ---------------------------------------------------------------------------- cued holds


class CuedHoldProtocol:
    """Cue, window and record the paper's cued holds during a session (see module doc)."""

    def __init__(self, *, seed: int, classes: Sequence[str], rounds: int = 6, form_s: float = 5.0,
                 record_s: float = 6.0, say: Callable[[str], None] | None = None) -> None:
        from igate.analysis.gesture_eval import cued_hold_schedule

        self.holds = cued_hold_schedule(seed, rounds, classes=tuple(classes), form_s=form_s, record_s=record_s)
        self.say = say or (lambda msg: None)
        self.t0: float | None = None
        self._next = 0  # next hold to cue
        self.records: list[dict[str, Any]] = []

    def start(self, run: Any, t0: float) -> None:
        self.t0 = float(t0)

    @property
    def duration_s(self) -> float:
        return self.holds[-1].record_end_s if self.holds else 0.0

    def done(self, now: float) -> bool:
        return self.t0 is not None and now >= self.t0 + self.duration_s

    def _active(self, now: float):
        if self.t0 is None:
            return None
        for h in self.holds[max(0, self._next - 1): self._next + 1]:
            if self.t0 + h.cue_s <= now < self.t0 + h.record_end_s:
                return h
        return None

    def on_step(self, run: Any, now: float) -> None:
        """Give every cue whose time has come and write its trial row."""
        if self.t0 is None:
            self.start(run, now)
        assert self.t0 is not None
        while self._next < len(self.holds) and now >= self.t0 + self.holds[self._next].cue_s:
            h = self.holds[self._next]
            run.write("trials", {
                "trial_id": f"hold-{h.hold_id:02d}", "kind": "cued_hold", "cue": h.cue,
                "t_start": self.t0 + h.record_start_s, "t_end": self.t0 + h.record_end_s,
                "notes": f"round {h.round_index + 1}; cued at {self.t0 + h.cue_s:.3f} s; "
                         f"{h.record_start_s - h.cue_s:g} s to form",
            })
            self.say(f"hold {h.hold_id + 1}/{len(self.holds)}: show {h.cue}")
            self._next += 1

    def cue_text(self, now: float) -> str | None:
        h = self._active(now)
        if h is None or self.t0 is None:
            return None
        if now < self.t0 + h.record_start_s:
            return f"CUE {h.cue}: form it ({self.t0 + h.record_start_s - now:.1f} s)"
        return f"RECORDING {h.cue} ({self.t0 + h.record_end_s - now:.1f} s left)"

    def on_frame(self, *, seq: int, t_rx: float, hands_ran: bool, hand: Any, prediction: str | None) -> None:
        """Keep one hold record per frame inside a recorded window on which Hands ran."""
        if self.t0 is None or not hands_ran:
            return
        for h in self.holds[max(0, self._next - 2): self._next]:
            if self.t0 + h.record_start_s <= t_rx <= self.t0 + h.record_end_s:
                rec: dict[str, Any] = {"hold_id": h.hold_id, "cue": h.cue, "seq": seq, "t_rx": t_rx,
                                       "hand_detected": hand is not None,
                                       "prediction": (prediction or "none") if hand is not None else "none"}
                if hand is not None:
                    for i, (x, y, z) in enumerate(hand.landmarks_norm[:, :3]):
                        rec[f"x{i}"], rec[f"y{i}"], rec[f"z{i}"] = float(x), float(y), float(z)
                self.records.append(rec)
                return

    def write_holds_csv(self, path: str | Path) -> Path:
        """The hold-records CSV (``igate eval gesture --holds``); one row per recorded frame."""
        p = Path(path)
        cols = ["hold_id", "cue", "prediction", "hand_detected", "seq", "t_rx"] + [
            f"{a}{i}" for i in range(21) for a in "xyz"]
        with open(p, "w", newline="", encoding="utf-8") as fh:
            w = csv.DictWriter(fh, fieldnames=cols, lineterminator="\n")
            w.writeheader()
            for r in self.records:
                w.writerow({**r, "hand_detected": int(bool(r["hand_detected"]))})
        return p


# ---------------------------------------------------------------------------- scripted trials


@dataclass(frozen=True)
class ScriptedTrial:
    trial_id: str
    kind: str
    cue: str
    start_s: float
    end_s: float
    expected: str


def _num(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def load_trial_script(path: str | Path) -> list[ScriptedTrial]:
    """Parse and validate a YAML trial script; errors name the file, the entry and the key."""
    import yaml

    p = Path(path)
    try:
        data = yaml.safe_load(p.read_text(encoding="utf-8"))
    except OSError as e:
        raise ProtocolError(f"--trials {str(p)!r}: cannot read ({e.strerror})") from None
    except UnicodeDecodeError as e:
        raise ProtocolError(f"--trials {str(p)!r}: not UTF-8 text (byte {e.start}); expected a YAML trial script") from None
    except yaml.YAMLError as e:
        raise ProtocolError(f"--trials {str(p)!r}: not valid YAML ({e})") from None
    if isinstance(data, dict) and "trials" in data:
        data = data["trials"]
    if not isinstance(data, list) or not data:
        raise ProtocolError(f"{p}: expected a non-empty list of trials {{id, kind, cue, start_s, end_s, expected}}")
    out: list[ScriptedTrial] = []
    seen: set[str] = set()
    for k, t in enumerate(data):
        where = f"{p}: trial #{k + 1}"
        if not isinstance(t, dict):
            raise ProtocolError(f"{where}: expected a mapping, got {t!r}")
        unknown = sorted(set(t) - {"id", "kind", "cue", "start_s", "end_s", "expected", "notes"})
        if unknown:
            raise ProtocolError(f"{where}: unknown key(s) {unknown}; expected id, kind, cue, start_s, end_s, expected")
        tid = str(t.get("id", "")).strip()
        if not tid:
            raise ProtocolError(f"{where}: 'id' is required")
        if tid in seen:
            raise ProtocolError(f"{where}: duplicate id {tid!r}")
        seen.add(tid)
        kind = t.get("kind", "flight")
        if kind not in TRIAL_KINDS:
            raise ProtocolError(f"{where} ({tid}): kind {kind!r}; expected one of {', '.join(TRIAL_KINDS)}")
        a, b = t.get("start_s"), t.get("end_s")
        if not (_num(a) and _num(b)) or not (0 <= a < b):
            raise ProtocolError(f"{where} ({tid}): need numbers 0 <= start_s < end_s; got {a!r}, {b!r}")
        exp = str(t.get("expected") or "").strip()
        if exp:
            parts = [x.strip() for x in exp.split("->")]
            if len(parts) != 2 or any(x not in _MODES for x in parts):
                raise ProtocolError(f"{where} ({tid}): expected {exp!r}; want 'A->B' with modes among "
                                    f"{', '.join(_MODES)}")
            exp = "->".join(parts)
        out.append(ScriptedTrial(tid, str(kind), str(t.get("cue") or ""), float(a), float(b), exp))
    return out


class ScriptedTrials:
    """Writes a script's trials at arming and shows the active cue."""

    def __init__(self, trials: Sequence[ScriptedTrial]) -> None:
        self.trials = list(trials)
        self.t0: float | None = None

    def start(self, run: Any, t0: float) -> None:
        self.t0 = float(t0)
        for t in self.trials:
            run.write("trials", {"trial_id": t.trial_id, "kind": t.kind, "cue": t.cue,
                                 "t_start": self.t0 + t.start_s, "t_end": self.t0 + t.end_s,
                                 "expected_transition": t.expected or None, "notes": "scripted"})

    def on_step(self, run: Any, now: float) -> None:
        if self.t0 is None:
            self.start(run, now)

    def cue_text(self, now: float) -> str | None:
        if self.t0 is None:
            return None
        act = [t for t in self.trials if self.t0 + t.start_s <= now <= self.t0 + t.end_s]
        if not act:
            return None
        t = act[0]
        return f"TRIAL {t.trial_id}: {t.cue or t.expected} ({self.t0 + t.end_s - now:.1f} s left)"

    def done(self, now: float) -> bool:
        return False  # a script never ends the flight by itself
