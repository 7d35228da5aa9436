"""``igate check RUN [--prereg FILE]``: the paper's regression test.

A run fails when its manifest and its per-frame columns disagree.  The checks
(each failure names the check, the figure or column, and the data rows — row N is
the N-th data row of the CSV, line N + 1 of the file):

``schema``        manifest ``schema_version`` is the one this IGate reads; ``schema.json``
                  states the same version and the same columns; every CSV header has
                  exactly the schema's columns; no table lost its last row to a crash.
``classifier``    the manifest's classifier is ``rule`` or ``svm`` and equals the
                  config's ``gesture.classifier``; that classifier's latency column
                  (``rule_ms``/``svm_ms``) is filled on every frame where ``hands_ran``
                  and ``n_hands > 0`` (a hand reached the classifier) and empty where
                  Hands did not run; the other classifier's column is empty everywhere.
``classifier_model`` / ``embedder_model``
                  an SVM names its model file and SHA-256 (and a config pin, if set,
                  equals it); the embedder's name and crop equal the config's; a model
                  file named in the manifest that is present on disk hashes to the
                  recorded SHA-256.  A relative path is looked up against the run
                  directory, its parent (the runs directory), the parent of that (the
                  launch directory with the default ``runs_dir``), then the CWD.  A file
                  absent everywhere is a note, not a failure (runs are checked on other
                  machines).
``throttling``    deduplicated frames have ``consumed_index`` 0, 1, 2, ...; ``hands_ran``
                  is true exactly on frames with ``consumed_index % hands_every_n == 0``
                  and ``faces_ran`` exactly on ``consumed_index % faces_every_n == faces_phase``
                  (config ``perception``); a stage that ran has its cost filled; a
                  throttled column (hand: hand_ms n_hands handedness hand_scale gesture
                  gesture_confidence rule_ms svm_ms; face: face_ms n_faces face_area_frac,
                  and a non-zero embed_submitted) filled where its stage did not run fails.
``time_definitions``
                  derived latency columns equal their definitions (schema.TIME_DEFINITIONS)
                  within 1 µs: frame_age_ms, camera_to_command_ms (and the decision's t_rx
                  equals its frame's), transmit_wait_ms, and rc_jitter_ms against one t_0
                  and the configured ``control.rc_rate_hz`` period.
``prereg``        only with ``--prereg FILE``: the file's SHA-256 equals the manifest's
                  ``prereg_sha256``, and the ``model_sha256: <hex>`` line it must contain
                  equals the manifest classifier's ``model_sha256`` (an optional
                  ``embedder_sha256: <hex>`` line is compared with the embedder's).
"""

from __future__ import annotations

import hashlib
import json
import math
import re
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence, TextIO

from igate.errors import UserError
from igate.runlog import SCHEMA_VERSION, TABLES, Run, load_run
from igate.runlog.manifest import sha256_file
from igate.runlog.schema import OLDEST_READABLE_VERSION, columns, columns_at

#: Derived time columns must equal their definition to this (ms); the writer stores
#: repr() floats, so a faithful log differs by ~1e-12 ms, and a real error by far more.
TIME_TOL_MS = 1e-3
MAX_ROWS_LISTED = 10

HAND_COLUMNS = ("hand_ms", "n_hands", "handedness", "hand_scale", "gesture", "gesture_confidence",
                "rule_ms", "svm_ms")
FACE_COLUMNS = ("face_ms", "n_faces", "face_area_frac")

_HEX64 = re.compile(r"^[0-9a-f]{64}$")


class CheckError(UserError):
    """A check that cannot even start (e.g. an unreadable preregistration file)."""


@dataclass(frozen=True)
class Failure:
    check: str
    figure: str  # the column, manifest key or figure that disagrees
    message: str
    rows: tuple[int, ...] = ()

    def line(self) -> str:
        rows = ""
        if self.rows:
            shown = ", ".join(str(r) for r in self.rows[:MAX_ROWS_LISTED])
            more = f" (+{len(self.rows) - MAX_ROWS_LISTED} more)" if len(self.rows) > MAX_ROWS_LISTED else ""
            rows = f" [rows {shown}{more}]"
        return f"FAIL {self.check}: {self.figure}: {self.message}{rows}"


@dataclass
class CheckReport:
    run_path: Path
    failures: list[Failure] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    checks_run: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return not self.failures

    def failed_checks(self) -> set[str]:
        return {f.check for f in self.failures}

    def figures(self) -> set[str]:
        return {f.figure for f in self.failures}


# --------------------------------------------------------------------------- helpers


def _num(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _filled(v: Any) -> bool:
    return v is not None and v != ""


def _cfg(run_manifest: Mapping[str, Any], section: str, key: str) -> Any:
    cfg = run_manifest.get("config") or {}
    sec = cfg.get(section) if isinstance(cfg, Mapping) else None
    return sec.get(key) if isinstance(sec, Mapping) else None


def resolve_model_path(run_dir: Path, model_path: str) -> Path | None:
    """Where a manifest's model path is on disk (see the module doc), or None."""
    p = Path(model_path)
    if p.is_absolute():
        return p if p.is_file() else None
    for base in (run_dir, run_dir.parent, run_dir.parent.parent, Path.cwd()):
        q = base / p
        if q.is_file():
            return q
    return None


def _row_numbers(run: Run, table: str) -> dict[int, int]:
    return {id(r): i for i, r in enumerate(run.tables.get(table, []), start=1)}


# --------------------------------------------------------------------------- checks


def _check_schema(run_dir: Path, manifest: Mapping[str, Any], rep: CheckReport) -> bool:
    """Returns False when the tables cannot be read with this schema at all."""
    rep.checks_run.append("schema")
    version = manifest.get("schema_version")
    # Older runs are checked against the columns of their own version (schema.COLUMNS_ADDED:
    # load_run migrates them by reading the later columns as empty).
    if isinstance(version, bool) or not isinstance(version, int) or not OLDEST_READABLE_VERSION <= version <= SCHEMA_VERSION:
        rep.failures.append(Failure("schema", "manifest.schema_version",
                                    f"{version!r}; this IGate reads schema versions {OLDEST_READABLE_VERSION}..{SCHEMA_VERSION}"))
        return False
    sj = run_dir / "schema.json"
    try:
        doc = json.loads(sj.read_text(encoding="utf-8"))
    except FileNotFoundError:
        rep.failures.append(Failure("schema", "schema.json", "missing"))
        doc = None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        rep.failures.append(Failure("schema", "schema.json", f"not valid JSON ({e})"))
        doc = None
    if isinstance(doc, Mapping):
        if doc.get("schema_version") != version:
            rep.failures.append(Failure("schema", "schema.json.schema_version",
                                        f"{doc.get('schema_version')!r} != manifest {version!r}"))
        tables = doc.get("tables") or {}
        for t in TABLES:
            got = [c.get("name") for c in tables.get(t, [])] if isinstance(tables.get(t), list) else None
            if got != list(columns_at(version, t)):
                rep.failures.append(Failure("schema", f"schema.json.tables.{t}",
                                            f"columns {got} differ from schema {version}'s {list(columns_at(version, t))}"))
    for t in TABLES:
        p = run_dir / f"{t}.csv"
        try:
            with open(p, encoding="utf-8", newline="") as fh:
                header = fh.readline().rstrip("\n").split(",")
                fh.seek(0)
                data = fh.read()
        except (OSError, UnicodeDecodeError):
            continue  # load_run reports a missing or non-UTF-8 table with its own error
        extra = [c for c in header if c not in columns(t)]
        if extra:
            rep.failures.append(Failure("schema", f"{t}.csv header", f"column(s) {extra} are not in the schema"))
        if data and not data.endswith("\n"):
            n_rows = data.count("\n")  # complete lines incl. the header = index of the partial row
            rep.failures.append(Failure("schema", f"{t}.csv",
                                        f"row {n_rows} (line {n_rows + 1}) is incomplete: the run did not end cleanly",
                                        (n_rows,)))
    return True


def _check_classifier(run: Run, frames: list[dict[str, Any]], rows: Mapping[int, int], rep: CheckReport) -> None:
    rep.checks_run.append("classifier")
    clf = run.manifest.get("classifier") or {}
    name = clf.get("name") if isinstance(clf, Mapping) else None
    if name not in ("rule", "svm"):
        rep.failures.append(Failure("classifier", "manifest.classifier.name", f"{name!r}; expected 'rule' or 'svm'"))
        return
    cfg_name = _cfg(run.manifest, "gesture", "classifier")
    if cfg_name != name:
        rep.failures.append(Failure("classifier", "config.gesture.classifier",
                                    f"{cfg_name!r} but the manifest's classifier is {name!r}"))
    active, other = ("rule_ms", "svm_ms") if name == "rule" else ("svm_ms", "rule_ms")
    missing = [rows[id(f)] for f in frames
               if f.get("hands_ran") is True and (f.get("n_hands") or 0) > 0 and not _num(f.get(active))]
    if missing:
        rep.failures.append(Failure("classifier", f"frames.{active}",
                                    f"empty on {len(missing)} frame(s) where a hand reached the {name} classifier",
                                    tuple(missing)))
    wrong = [rows[id(f)] for f in frames if _filled(f.get(other))]
    if wrong:
        rep.failures.append(Failure("classifier", f"frames.{other}",
                                    f"filled on {len(wrong)} frame(s) although the manifest names {name!r}",
                                    tuple(wrong)))


def _check_model(run: Run, section: str, rep: CheckReport) -> None:
    check = f"{section}_model"
    rep.checks_run.append(check)
    info = run.manifest.get(section) or {}
    if not isinstance(info, Mapping):
        rep.failures.append(Failure(check, f"manifest.{section}", "not a mapping"))
        return
    path, sha = info.get("model_path"), info.get("model_sha256")
    if section == "classifier":
        if info.get("name") == "svm":
            if not path:
                rep.failures.append(Failure(check, "manifest.classifier.model_path", "empty for classifier 'svm'"))
            if not sha:
                rep.failures.append(Failure(check, "manifest.classifier.model_sha256", "empty for classifier 'svm'"))
            pin = _cfg(run.manifest, "gesture", "model_sha256")
            if pin and sha and pin.lower() != str(sha).lower():
                rep.failures.append(Failure(check, "config.gesture.model_sha256",
                                            f"pin {pin} != manifest.classifier.model_sha256 {sha}"))
    else:
        for key, cfg_key in (("name", "embedder"), ("crop", "crop")):
            want = _cfg(run.manifest, "identity", cfg_key)
            if want is not None and info.get(key) != want:
                rep.failures.append(Failure(check, f"manifest.embedder.{key}",
                                            f"{info.get(key)!r} but config identity.{cfg_key} is {want!r}"))
        if not sha:
            rep.failures.append(Failure(check, "manifest.embedder.model_sha256", "empty"))
    if sha and not _HEX64.match(str(sha).lower()):
        rep.failures.append(Failure(check, f"manifest.{section}.model_sha256", f"{sha!r} is not a SHA-256 hex digest"))
    if path:
        found = resolve_model_path(run.path, str(path))
        if found is None:
            rep.notes.append(f"{section} model {path!r} is not on this machine: its SHA-256 was not verified")
        elif sha:
            actual = sha256_file(found)
            if actual != str(sha).lower():
                rep.failures.append(Failure(check, f"manifest.{section}.model_sha256",
                                            f"{found} hashes to {actual}, the manifest records {sha}"))


def _check_throttling(run: Run, frames: list[dict[str, Any]], rows: Mapping[int, int], rep: CheckReport) -> None:
    rep.checks_run.append("throttling")
    ns: dict[str, int] = {}
    for key in ("hands_every_n", "faces_every_n"):
        v = _cfg(run.manifest, "perception", key)
        if not isinstance(v, int) or isinstance(v, bool) or v < 1:
            rep.failures.append(Failure("throttling", f"config.perception.{key}", f"{v!r}; expected an integer >= 1"))
        else:
            ns[key] = v
    bad_index = [rows[id(f)] for i, f in enumerate(frames) if f.get("consumed_index") != i]
    if bad_index:
        rep.failures.append(Failure("throttling", "frames.consumed_index",
                                    "not 0, 1, 2, ... over the deduplicated frames; throttling cannot be verified",
                                    tuple(bad_index)))
        return
    # Faces run on consumed_index % faces_every_n == faces_phase (config; 0 when a
    # manifest predates the key): phase 1 interleaves them with the hands frames.
    phase_v = _cfg(run.manifest, "perception", "faces_phase")
    phases = {"hands_every_n": 0, "faces_every_n": phase_v if isinstance(phase_v, int) and not isinstance(phase_v, bool) else 0}
    for stage, key, ran_col, cost_col, cols in (
        ("hands", "hands_every_n", "hands_ran", "hand_ms", HAND_COLUMNS),
        ("faces", "faces_every_n", "faces_ran", "face_ms", FACE_COLUMNS),
    ):
        n = ns.get(key)
        if n is not None:
            ph = phases[key]
            off = [rows[id(f)] for f in frames if (f.get(ran_col) is True) != (f["consumed_index"] % n == ph)]
            if off:
                rep.failures.append(Failure("throttling", f"frames.{ran_col}",
                                            f"does not match every {n}th consumed frame (consumed_index % {n} == {ph}) "
                                            f"on {len(off)} frame(s)", tuple(off)))
            ran = sum(1 for f in frames if f.get(ran_col) is True)
            rep.notes.append(f"{stage} ran on {ran}/{len(frames)} frames (configured every {n})")
        nocost = [rows[id(f)] for f in frames if f.get(ran_col) is True and not _num(f.get(cost_col))]
        if nocost:
            rep.failures.append(Failure("throttling", f"frames.{cost_col}",
                                        f"empty on {len(nocost)} frame(s) where {ran_col} is 1", tuple(nocost)))
        for col in cols:
            filled = [rows[id(f)] for f in frames if f.get(ran_col) is not True and _filled(f.get(col))]
            if filled:
                rep.failures.append(Failure("throttling", f"frames.{col}",
                                            f"filled on {len(filled)} frame(s) where {ran_col} is 0", tuple(filled)))
    emb = [rows[id(f)] for f in frames if f.get("faces_ran") is not True and (f.get("embed_submitted") or 0) != 0]
    if emb:
        rep.failures.append(Failure("throttling", "frames.embed_submitted",
                                    f"non-zero on {len(emb)} frame(s) where faces_ran is 0", tuple(emb)))


def _mismatch(rows_iter: Iterable[tuple[int, Any, float | None]]) -> list[int]:
    out = []
    for rowno, logged, expected in rows_iter:
        if expected is None:
            continue
        if not _num(logged) or abs(logged - expected) > TIME_TOL_MS:
            out.append(rowno)
    return out


def _check_times(run: Run, frames: list[dict[str, Any]], rep: CheckReport) -> None:
    rep.checks_run.append("time_definitions")
    frow = _row_numbers(run, "frames")

    def diff_ms(a: Any, b: Any) -> float | None:
        return (a - b) * 1000.0 if _num(a) and _num(b) else None

    bad = _mismatch((frow[id(f)], f.get("frame_age_ms"), diff_ms(f.get("t_consume"), f.get("t_rx"))) for f in frames)
    if bad:
        rep.failures.append(Failure("time_definitions", "frames.frame_age_ms",
                                    "differs from (t_consume - t_rx) * 1000", tuple(bad)))
    drow = _row_numbers(run, "decisions")
    decs = [d for d in run.tables.get("decisions", []) if d.get("source") == "frame"]
    bad = _mismatch((drow[id(d)], d.get("camera_to_command_ms"), diff_ms(d.get("t"), d.get("t_rx"))) for d in decs)
    if bad:
        rep.failures.append(Failure("time_definitions", "decisions.camera_to_command_ms",
                                    "differs from (t - t_rx) * 1000", tuple(bad)))
    t_rx_of = {f.get("seq"): f.get("t_rx") for f in frames}
    bad = [drow[id(d)] for d in decs
           if d.get("seq") in t_rx_of and _num(d.get("t_rx")) and _num(t_rx_of[d["seq"]])
           and abs(d["t_rx"] - t_rx_of[d["seq"]]) * 1000.0 > TIME_TOL_MS]
    if bad:
        rep.failures.append(Failure("time_definitions", "decisions.t_rx",
                                    "differs from frames.t_rx of the same seq", tuple(bad)))
    crow = _row_numbers(run, "commands")
    rc = [c for c in run.tables.get("commands", []) if c.get("channel") == "rc"]
    bad = _mismatch((crow[id(c)], c.get("transmit_wait_ms"), diff_ms(c.get("t_sent"), c.get("t_setpoint")))
                    for c in rc)
    if bad:
        rep.failures.append(Failure("time_definitions", "commands.transmit_wait_ms",
                                    "differs from (t_sent - t_setpoint) * 1000", tuple(bad)))
    rate = _cfg(run.manifest, "control", "rc_rate_hz")
    indexed = [c for c in rc if isinstance(c.get("rc_index"), int) and _num(c.get("t_sent"))]
    if indexed and _num(rate) and rate > 0:
        period = 1.0 / float(rate)
        first = min(indexed, key=lambda c: c["rc_index"])
        j0 = first.get("rc_jitter_ms") if _num(first.get("rc_jitter_ms")) else 0.0
        best: list[int] | None = None
        # t_0 is the schedule's origin; row i0's logged jitter puts it at t_sent0 ± j0.
        for sign in (-1.0, 1.0):
            t0 = first["t_sent"] - first["rc_index"] * period + sign * j0 / 1000.0
            bad = _mismatch(
                (crow[id(c)], c.get("rc_jitter_ms"), abs(c["t_sent"] - (t0 + c["rc_index"] * period)) * 1000.0)
                for c in indexed
            )
            if best is None or len(bad) < len(best):
                best = bad
        if best:
            rep.failures.append(Failure("time_definitions", "commands.rc_jitter_ms",
                                        f"differs from |t_sent - (t_0 + i * {period * 1000:g} ms)| for any single t_0",
                                        tuple(best)))


def _check_prereg(run: Run, prereg: Path, rep: CheckReport) -> None:
    rep.checks_run.append("prereg")
    try:
        data = prereg.read_bytes()
    except OSError as e:
        raise CheckError(f"preregistration file {str(prereg)!r}: cannot read ({e.strerror})") from None
    actual = hashlib.sha256(data).hexdigest()
    recorded = run.manifest.get("prereg_sha256")
    if not recorded:
        rep.failures.append(Failure("prereg", "manifest.prereg_sha256",
                                    f"empty, but --prereg {prereg} was given (hash {actual})"))
    elif str(recorded).lower() != actual:
        rep.failures.append(Failure("prereg", "manifest.prereg_sha256",
                                    f"{recorded} but {prereg} hashes to {actual}"))
    text = data.decode("utf-8", errors="replace")
    for key, section in (("model_sha256", "classifier"), ("embedder_sha256", "embedder")):
        named = re.findall(rf"^\s*{key}\s*:\s*([0-9A-Fa-f]{{64}})\s*$", text, flags=re.MULTILINE)
        if not named:
            if key == "model_sha256":
                rep.failures.append(Failure("prereg", "prereg.model_sha256",
                                            f"{prereg} names no 'model_sha256: <64 hex>' line"))
            continue
        want = (run.manifest.get(section) or {}).get("model_sha256")
        for h in named:
            if not want or h.lower() != str(want).lower():
                rep.failures.append(Failure("prereg", f"manifest.{section}.model_sha256",
                                            f"{want!r} but the preregistration names {h.lower()}"))


# --------------------------------------------------------------------------- entry points


def check_run(run_dir: str | Path, *, prereg: str | Path | None = None) -> CheckReport:
    """Run every check; raises :class:`~igate.runlog.RunLogError` for an unreadable run."""
    p = Path(run_dir)
    rep = CheckReport(p)
    mpath = p / "manifest.json"
    manifest: Any = None
    if p.is_dir() and mpath.is_file():
        try:
            manifest = json.loads(mpath.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, json.JSONDecodeError):
            manifest = None  # load_run below raises the precise error
    if isinstance(manifest, Mapping) and not _check_schema(p, manifest, rep):
        return rep
    run = load_run(p)
    rep.notes.extend(run.warnings)
    rep.checks_run.append("rows")
    for t in ("frames", "decisions"):
        if not run.tables.get(t):
            # every check below is vacuous on an empty table: a run with no rows is no pass
            rep.failures.append(Failure("rows", f"{t}.csv", "no rows; a run records every frame and decision"))
    seen: set[Any] = set()
    frames = []
    for f in run.tables.get("frames", []):
        if f.get("seq") in seen:
            continue
        seen.add(f.get("seq"))
        frames.append(f)
    if len(frames) != len(run.tables.get("frames", [])):
        rep.notes.append(f"{len(run.tables['frames']) - len(frames)} duplicate frame row(s) ignored (same seq)")
    rows = _row_numbers(run, "frames")
    _check_classifier(run, frames, rows, rep)
    _check_model(run, "classifier", rep)
    _check_model(run, "embedder", rep)
    _check_throttling(run, frames, rows, rep)
    _check_times(run, frames, rep)
    if prereg is not None:
        _check_prereg(run, Path(prereg), rep)
    elif run.manifest.get("prereg_sha256"):
        rep.notes.append("the manifest records a preregistration hash; pass --prereg FILE to verify it")
    return rep


def main_check(run: str | Path, *, prereg: str | Path | None = None, out: TextIO | None = None) -> int:
    """Print the check's verdict; 0 when every check passes, 1 otherwise."""
    stream = out if out is not None else sys.stdout
    rep = check_run(run, prereg=prereg)
    for n in rep.notes:
        print(f"note: {n}", file=stream)
    for f in rep.failures:
        print(f.line(), file=stream)
    verdict = "PASS" if rep.ok else f"FAIL ({len(rep.failures)} failure(s) in {', '.join(sorted(rep.failed_checks()))})"
    print(f"{verdict}: igate check {rep.run_path} ran {', '.join(rep.checks_run)}", file=stream)
    return 0 if rep.ok else 1
