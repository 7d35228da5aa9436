"""The cued distance sweep (the paper's Fig. 3): the authorization envelope and the
standoff calibration.

A sweep is a set of **standoff marks**: at each declared distance d the operator
stands (or a run's cued hold was flown) and the frames are scored against the
template.  Per mark this reports

* frames, failures to acquire (no face detected), scored frames;
* the authorization rate with a Wilson interval -- **through the gate** (the
  Schmitt trigger replayed over the mark's frames in order, or the ``authorized``
  column a run logged) and **per frame** (S_t >= tau_on), both over scored frames,
  the paper's denominator ("5,103 scored frames at eight marked distances");
* the median apparent face size: sqrt(w h) of the applied face's box in px, and
  rho_t = w h / frame area;
* score median / mean / sd, and the share of scores inside the background
  population (:mod:`igate.analysis.faces.background`) when one is given.

**Envelope.**  A mark is *admitting* when its through-the-gate rate is >=
``min_rate`` (default 0.8: the paper's marks inside its 0.5-1.5 m envelope admit
80-95 %, the next one 37 %) and its failure-to-acquire share is <= ``max_fta``
(default 0.5: a mark where the face is mostly not even found is not usable however
the few scored frames fare).  The envelope is the longest run of consecutive
admitting marks in distance order (the nearest such run on ties).

**Standoff calibration.**  Over the frames with an applied face at the marks inside
the envelope, m = median(sqrt(rho_t) * d); the face follower's target area fraction
rho* then corresponds to d* = m / sqrt(rho*) (the paper: m = 0.258 m, rho* = 0.075
-> 0.94 m).  Through a pinhole, sqrt(rho) = box_m * F / (d * sqrt(W H)), so m is
box_m * F / sqrt(W H): a constant of the optics and of the detector's box, which is
why it transfers from the sweep to the follower.

Sources (``load_sweep``)
------------------------
* a **folder** whose entries are named by distance -- a sub-folder of images, a
  video or an image per mark: ``0.5m/``, ``150cm.mp4``, ``1.25 m.png``, ``2.mp4``
  (a bare number is metres); entries sharing a distance are pooled;
* a **CSV** with a header: ``distance_m`` and ``path`` (relative to the CSV), and
  optionally ``frame_start``/``frame_end`` (inclusive frame indices of a video) or
  ``t_start``/``t_end`` (seconds on a run's clock, for a run directory);
* a **run directory**: the marks are its ``trials`` rows whose ``cue`` names a
  distance (``1.5m``, ``d=150cm``), windows ``[t_start, t_end]``.  A run's frames are
  not re-embedded (no image is kept): its logged ``similarity``/``authorized``/
  ``face_area_frac``/``n_faces`` are used; ``face_area_frac`` is the *largest* face of
  a detection frame (what the run logs), and box px assumes ``frame_size_px``
  (default the Tello's 960x720).
"""

from __future__ import annotations

import csv
import math
import re
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from igate.analysis.faces.evaluate import IMAGE_EXTS, VIDEO_EXTS, EvaluationError, Item, collect_items, replay_gate

DEFAULT_MIN_RATE = 0.8
DEFAULT_MAX_FTA = 0.5
TELLO_FRAME_PX = (960, 720)

_NAME_RE = re.compile(r"^\s*(?P<v>\d+(?:\.\d+)?)\s*(?P<u>mm|cm|m)?(?![0-9a-z])", re.IGNORECASE)
_CUE_RE = re.compile(r"(?P<v>\d+(?:\.\d+)?)\s*(?P<u>mm|cm|m)(?![a-z])", re.IGNORECASE)
_UNIT = {None: 1.0, "m": 1.0, "cm": 0.01, "mm": 0.001}


class SweepError(EvaluationError):
    """A sweep source that cannot be read as standoff marks."""


def parse_distance_m(text: str, *, need_unit: bool = False) -> float | None:
    """``'1.5m'`` -> 1.5, ``'150cm'`` -> 1.5, ``'2'`` -> 2.0 (unless ``need_unit``);
    a name like ``'1.25m.mp4'`` reads its leading distance.  None if there is none."""
    m = (_CUE_RE.search(text) if need_unit else _NAME_RE.match(text))
    if m is None:
        return None
    u = m.group("u").lower() if m.group("u") else None
    d = float(m.group("v")) * _UNIT[u]
    return d if d > 0 else None


# --------------------------------------------------------------------------- sources


@dataclass
class MarkSource:
    """Where one mark's frames come from: evaluation items and/or run windows."""

    distance_m: float
    items: list[Item] = field(default_factory=list)
    run_windows: list[tuple[str, float, float]] = field(default_factory=list)  # (run dir, t_start, t_end)
    sources: list[str] = field(default_factory=list)


def _is_run_dir(p: Path) -> bool:
    return p.is_dir() and (p / "manifest.json").exists() and (p / "frames.csv").exists()


def _marks_from_run(run_dir: Path) -> list[MarkSource]:
    from igate.runlog.reader import load_run

    run = load_run(run_dir)
    marks: dict[float, MarkSource] = {}
    for r in run.tables.get("trials", []):
        d = parse_distance_m(str(r.get("cue") or ""), need_unit=True)
        if d is None or r.get("t_start") is None or r.get("t_end") is None:
            continue
        m = marks.setdefault(d, MarkSource(d))
        m.run_windows.append((str(run_dir), float(r["t_start"]), float(r["t_end"])))
        m.sources.append(f"{run_dir}:trial {r.get('trial_id')}")
    if not marks:
        raise SweepError(
            f"sweep run {run_dir}: no trials row has a cue naming a distance (expected cues like '1.5m' or '150cm')"
        )
    return [marks[d] for d in sorted(marks)]


def _marks_from_folder(folder: Path, *, frame_step: int) -> list[MarkSource]:
    marks: dict[float, MarkSource] = {}
    bad = []
    for child in sorted(folder.iterdir()):
        if child.name.startswith("."):
            continue
        media = child.is_dir() or child.suffix.lower() in IMAGE_EXTS | VIDEO_EXTS
        if not media:
            continue
        d = parse_distance_m(child.name)
        if d is None:
            bad.append(child.name)
            continue
        m = marks.setdefault(d, MarkSource(d))
        m.items += collect_items(child, frame_step=frame_step)
        m.sources.append(str(child))
    if bad:
        raise SweepError(
            f"sweep folder {folder}: cannot read a distance from {bad} (expected names like 0.5m, 150cm, 1.25m.mp4)"
        )
    if not marks:
        raise SweepError(f"sweep folder {folder}: no entries named by distance (expected e.g. 0.5m/, 1.0m.mp4)")
    return [marks[d] for d in sorted(marks)]


def _marks_from_csv(path: Path, *, frame_step: int) -> list[MarkSource]:
    try:
        with open(path, newline="", encoding="utf-8") as fh:
            rows = list(csv.DictReader(fh))
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise SweepError(f"sweep CSV {path}: cannot read: {exc}") from exc
    if not rows or "distance_m" not in rows[0] or "path" not in rows[0]:
        raise SweepError(f"sweep CSV {path}: expected a header with columns distance_m and path")
    marks: dict[float, MarkSource] = {}
    for lineno, r in enumerate(rows, start=2):
        try:
            d = float(r["distance_m"])
        except (TypeError, ValueError):
            raise SweepError(f"sweep CSV {path} line {lineno}: distance_m {r['distance_m']!r} is not a number") from None
        if not d > 0:
            raise SweepError(f"sweep CSV {path} line {lineno}: distance_m must be > 0, got {d}")
        src = Path(r["path"] or "")
        src = src if src.is_absolute() else path.parent / src
        m = marks.setdefault(d, MarkSource(d))
        m.sources.append(str(src))

        def num(col: str) -> float | None:
            v = (r.get(col) or "").strip()
            if not v:
                return None
            try:
                return float(v)
            except ValueError:
                raise SweepError(f"sweep CSV {path} line {lineno}: {col} {v!r} is not a number") from None

        if _is_run_dir(src):
            t0, t1 = num("t_start"), num("t_end")
            if t0 is None or t1 is None or t1 < t0:
                raise SweepError(f"sweep CSV {path} line {lineno}: a run directory needs t_start <= t_end")
            m.run_windows.append((str(src), t0, t1))
            continue
        items = collect_items(src, frame_step=frame_step)
        f0, f1 = num("frame_start"), num("frame_end")
        if f0 is not None or f1 is not None:
            lo, hi = (f0 if f0 is not None else -math.inf), (f1 if f1 is not None else math.inf)
            items = [it for it in items if it.frame_index is not None and lo <= it.frame_index <= hi]
            if not items:
                raise SweepError(f"sweep CSV {path} line {lineno}: no frames of {src} in [{f0}, {f1}]")
        m.items += items
    return [marks[d] for d in sorted(marks)]


def load_sweep(source: str | Path, *, frame_step: int = 1) -> list[MarkSource]:
    """Standoff marks of a sweep source (folder, CSV or run directory; see module docstring)."""
    p = Path(source)
    if not p.exists():
        raise SweepError(f"sweep source {p} does not exist")
    if _is_run_dir(p):
        return _marks_from_run(p)
    if p.is_dir():
        return _marks_from_folder(p, frame_step=max(1, int(frame_step)))
    if p.suffix.lower() == ".csv":
        return _marks_from_csv(p, frame_step=max(1, int(frame_step)))
    raise SweepError(f"sweep source {p}: expected a folder of marks named by distance, a CSV, or a run directory")


# --------------------------------------------------------------------------- observations


@dataclass(frozen=True)
class FrameObs:
    """One frame of a mark.  ``detected``: None when face detection did not run on it
    (a run's throttled frames); ``score``: S_t applied (None = no scored crop);
    ``authorized``: a_t logged by a run (None: replay the gate)."""

    t_s: float
    detected: bool | None
    score: float | None
    box_px: float | None = None  # sqrt(w h) of the applied (item) or largest (run) face box
    area_frac: float | None = None  # rho_t = w h / (W H)
    authorized: bool | None = None


_SIZE_CACHE: dict[str, tuple[int, int]] = {}


def frame_size_px(item: Item) -> tuple[int, int]:
    """(width, height) of an item's image or video (header only, cached per file)."""
    if item.path in _SIZE_CACHE:
        return _SIZE_CACHE[item.path]
    p = Path(item.path)
    try:
        if p.suffix.lower() in VIDEO_EXTS:
            import av

            with av.open(str(p)) as c:
                cc = c.streams.video[0].codec_context
                size = (int(cc.width), int(cc.height))
        else:
            from PIL import Image

            with Image.open(p) as im:
                size = (int(im.size[0]), int(im.size[1]))
    except Exception as exc:  # noqa: BLE001 - any decoder failure is a bad input file
        raise SweepError(f"cannot read the frame size of {p}: {exc}") from exc
    _SIZE_CACHE[item.path] = size
    return size


def observe_items(items: Sequence[Item], probes: Sequence[Any], template: Any, *, still_period_s: float = 0.25) -> list[FrameObs]:
    """Frames of a mark from embedded evaluation probes: the applied face is the
    highest-cosine one (as the gate does); its box gives the size and rho_t."""
    from igate.analysis.faces.evaluate import _times

    times = _times(items, still_period_s)
    out = []
    for it, p, t in zip(items, probes, times):
        f = p.faces
        if f is None or not f.acquired:
            out.append(FrameObs(t, detected=False, score=None))  # failure to acquire (no usable face)
            continue
        cos = np.atleast_1d(np.asarray(template.cosine(f.embeddings), dtype=float))
        j = int(np.argmax(cos))
        _, _, w, h = f.boxes_px[j]
        width, height = frame_size_px(it)
        out.append(
            FrameObs(t, detected=True, score=float(cos[j]), box_px=math.sqrt(max(w, 0) * max(h, 0)),
                     area_frac=float(w * h / (width * height)))
        )
    return out


def observe_run_window(run: Any, t_start: float, t_end: float, *, frame_size: tuple[int, int] = TELLO_FRAME_PX) -> list[FrameObs]:
    """Frames of a run (a :class:`~igate.runlog.reader.Run`) consumed in [t_start, t_end]."""
    out = []
    area = float(frame_size[0] * frame_size[1])
    for r in run.tables.get("frames", []):
        t = r.get("t_consume")
        if t is None or not (t_start <= t <= t_end):
            continue
        det = None if not r.get("faces_ran") else bool((r.get("n_faces") or 0) > 0)
        af = r.get("face_area_frac") if det else None
        out.append(
            FrameObs(float(t), detected=det, score=r.get("similarity"),
                     box_px=math.sqrt(af * area) if af is not None else None, area_frac=af,
                     authorized=bool(r.get("authorized")) if r.get("authorized") is not None else None)
        )
    return out


# --------------------------------------------------------------------------- summary


def _rate(k: int, n: int) -> dict[str, Any]:
    from igate.analysis.faces.evaluate import _rate as rate

    return rate(k, n)


@dataclass
class SweepReport:
    tau_on: float
    tau_off: float
    k: int
    min_rate: float
    max_fta: float
    target_area_frac: float
    marks: list[dict[str, Any]]
    envelope_m: list[float] | None  # [nearest, farthest] mark inside the envelope
    standoff: dict[str, Any]
    table_iv: list[dict[str, Any]]
    background: dict[str, Any] | None = None

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    def write_csv(self, path: str | Path) -> Path:
        cols = ["distance_m", "n_frames", "n_scored", "fta", "gate_rate", "gate_ci_lo", "gate_ci_hi", "per_frame_rate",
                "median_box_px", "median_area_frac", "median_sqrt_rho_d_m", "score_median", "score_mean", "score_sd",
                "background_share", "inside_envelope"]
        p = Path(path)
        with open(p, "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(cols)
            for m in self.marks:
                g = m["gate"]
                bg = m["background_share"]
                w.writerow([m["distance_m"], m["n_frames"], m["n_scored"], m["fta"]["rate"], g["rate"],
                            g["ci95"][0] if g["ci95"] else None, g["ci95"][1] if g["ci95"] else None,
                            m["per_frame"]["rate"], m["median_box_px"], m["median_area_frac"], m["median_sqrt_rho_d_m"],
                            m["score_median"], m["score_mean"], m["score_sd"], bg["rate"] if bg else None,
                            int(m["inside_envelope"])])
        return p


def _envelope(admitting: list[bool]) -> list[int]:
    best: list[int] = []
    run: list[int] = []
    for i, ok in enumerate(admitting):
        run = run + [i] if ok else []
        if len(run) > len(best):
            best = list(run)
    return best


def summarise_sweep(
    marks: Sequence[tuple[float, Sequence[FrameObs]]],
    *,
    tau_on: float,
    tau_off: float,
    k: int = 3,
    absence_close_s: float = 2.0,
    target_area_frac: float = 0.075,
    background: Any = None,
    min_rate: float = DEFAULT_MIN_RATE,
    max_fta: float = DEFAULT_MAX_FTA,
) -> SweepReport:
    """Per-mark rates, the envelope and the standoff calibration from observations
    ``[(distance_m, frames), ...]`` (any order; reported by distance)."""
    if not marks:
        raise SweepError("a sweep needs at least one standoff mark")
    if not (0.0 < target_area_frac <= 1.0):
        raise SweepError(f"target_area_frac must be in (0, 1], got {target_area_frac}")
    rows: list[dict[str, Any]] = []
    scored_all: list[list[FrameObs]] = []
    gates_all: list[list[bool]] = []
    for d, obs in sorted(marks, key=lambda m: m[0]):
        obs = list(obs)
        if any(o.authorized is None for o in obs if o.score is not None):
            a = replay_gate([o.score for o in obs], [o.t_s for o in obs], tau_on=tau_on, tau_off=tau_off, k=k,
                            absence_close_s=absence_close_s)
        else:
            a = [bool(o.authorized) for o in obs]
        scored = [i for i, o in enumerate(obs) if o.score is not None]
        s = np.array([obs[i].score for i in scored], dtype=float)
        det = [o.detected for o in obs if o.detected is not None]
        gate_k = int(sum(a[i] for i in scored))
        sized = [o for o in obs if o.area_frac is not None]
        row = {
            "distance_m": float(d),
            "n_frames": len(obs),
            "n_detection_frames": len(det),
            "fta": _rate(sum(1 for x in det if not x), len(det)),
            "n_scored": len(scored),
            "gate": _rate(gate_k, len(scored)),
            "per_frame": _rate(int(np.sum(s >= tau_on)), len(scored)),
            "median_box_px": float(np.median(boxes)) if (boxes := [o.box_px for o in obs if o.box_px is not None]) else None,
            "median_area_frac": float(np.median([o.area_frac for o in sized])) if sized else None,
            "median_sqrt_rho_d_m": float(np.median([math.sqrt(o.area_frac) * d for o in sized])) if sized else None,
            "score_median": float(np.median(s)) if s.size else None,
            "score_mean": float(np.mean(s)) if s.size else None,
            "score_sd": float(np.std(s, ddof=1)) if s.size >= 2 else None,
            "background_share": background.share_inside(s) if background is not None else None,
        }
        fta = row["fta"]["rate"]
        row["admitting"] = bool(
            row["gate"]["rate"] is not None and row["gate"]["rate"] >= min_rate and (fta is None or fta <= max_fta)
        )
        rows.append(row)
        scored_all.append([obs[i] for i in scored])
        gates_all.append([a[i] for i in scored])
        row["_sized"] = sized  # removed below
    inside = set(_envelope([r["admitting"] for r in rows]))
    prods = []
    for i, r in enumerate(rows):
        r["inside_envelope"] = i in inside
        sized = r.pop("_sized")
        if i in inside:
            # applied faces of scored frames (items); a run's detection frames (see module docstring)
            use = [o for o in sized if o.score is not None] or sized
            prods += [math.sqrt(o.area_frac) * r["distance_m"] for o in use]
    envelope = [rows[min(inside)]["distance_m"], rows[max(inside)]["distance_m"]] if inside else None
    if prods:
        m = float(np.median(prods))
        d_star = m / math.sqrt(target_area_frac)
        standoff = {
            "median_sqrt_rho_d_m": m,
            "n_frames": len(prods),
            "target_area_frac": target_area_frac,
            "standoff_m": d_star,
            "standoff_inside_envelope": bool(envelope is not None and envelope[0] <= d_star <= envelope[1]),
        }
    else:
        standoff = {"median_sqrt_rho_d_m": None, "n_frames": 0, "target_area_frac": target_area_frac, "standoff_m": None,
                    "standoff_inside_envelope": False,
                    "note": "no mark inside the envelope has a sized face box"}
    table = []
    if inside:
        sc = [o for i in sorted(inside) for o in scored_all[i]]
        ga = [x for i in sorted(inside) for x in gates_all[i]]
        n = len(sc)
        table.append({"condition": f"sweep inside the envelope {envelope[0]:g}-{envelope[1]:g} m, per frame, tau={tau_on:.3f}",
                      "frames": n, "frr": float(np.mean([o.score < tau_on for o in sc])) if n else None})
        table.append({"condition": f"sweep inside the envelope {envelope[0]:g}-{envelope[1]:g} m, through the gate",
                      "frames": n, "frr": 1.0 - float(np.mean(ga)) if n else None})
    return SweepReport(
        tau_on=tau_on, tau_off=tau_off, k=k, min_rate=min_rate, max_fta=max_fta, target_area_frac=target_area_frac,
        marks=rows, envelope_m=envelope, standoff=standoff, table_iv=table,
        background=background.to_dict() if background is not None else None,
    )


def observe_marks(
    sources: Sequence[MarkSource],
    probes_by_mark: Sequence[Sequence[Any]],
    template: Any,
    *,
    still_period_s: float = 0.25,
    frame_size: tuple[int, int] = TELLO_FRAME_PX,
) -> list[tuple[float, list[FrameObs]]]:
    """Observations per mark: embedded items, then run windows (runs loaded once)."""
    from igate.runlog.reader import load_run

    runs: dict[str, Any] = {}
    out = []
    for src, probes in zip(sources, probes_by_mark):
        obs = observe_items(src.items, probes, template, still_period_s=still_period_s) if src.items else []
        for run_dir, t0, t1 in src.run_windows:
            if run_dir not in runs:
                runs[run_dir] = load_run(run_dir)
            obs += observe_run_window(runs[run_dir], t0, t1, frame_size=frame_size)
        out.append((src.distance_m, obs))
    return out


# --------------------------------------------------------------------------- figure


def plot_sweep(report: SweepReport, path: str | Path) -> Path:
    """Fig. 3: authorization (through the gate, Wilson 95 %) against standoff with frame
    counts; median face box; median similarity against tau_on / tau_off (and the
    background band)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    d = np.array([m["distance_m"] for m in report.marks])
    fig, axes = plt.subplots(3, 1, figsize=(5, 7), sharex=True)
    ax = axes[0]
    rate = np.array([np.nan if m["gate"]["rate"] is None else m["gate"]["rate"] for m in report.marks])
    lo = np.array([np.nan if m["gate"]["ci95"] is None else m["gate"]["ci95"][0] for m in report.marks])
    hi = np.array([np.nan if m["gate"]["ci95"] is None else m["gate"]["ci95"][1] for m in report.marks])
    ax.errorbar(d, rate, yerr=[rate - lo, hi - rate], fmt="o-", capsize=3, label="through the gate")
    pf = [np.nan if m["per_frame"]["rate"] is None else m["per_frame"]["rate"] for m in report.marks]
    ax.plot(d, pf, "s--", alpha=0.6, label="per frame")
    for x, m in zip(d, report.marks):
        ax.annotate(f"n={m['n_scored']}", (x, 1.02), ha="center", fontsize=5, rotation=90)
    if report.envelope_m:
        ax.axvspan(report.envelope_m[0], report.envelope_m[1], color="tab:green", alpha=0.1, label="envelope")
    if report.standoff.get("standoff_m"):
        ax.axvline(report.standoff["standoff_m"], color="k", linestyle=":", linewidth=1,
                   label=f"rho*={report.target_area_frac:g} at {report.standoff['standoff_m']:.2f} m")
    ax.set_ylim(-0.05, 1.1)
    ax.set_ylabel("authorized share")
    ax.legend(fontsize=6, loc="lower left")
    ax = axes[1]
    ax.plot(d, [np.nan if m["median_box_px"] is None else m["median_box_px"] for m in report.marks], "o-")
    ax.set_ylabel("median face box (px)")
    ax = axes[2]
    ax.plot(d, [np.nan if m["score_median"] is None else m["score_median"] for m in report.marks], "o-", label="median S")
    ax.axhline(report.tau_on, color="k", linewidth=1, label=f"tau_on {report.tau_on:.3f}")
    ax.axhline(report.tau_off, color="k", linestyle=":", linewidth=1, label=f"tau_off {report.tau_off:.3f}")
    bg = report.background
    if bg and bg.get("interval"):
        ax.axhspan(bg["interval"][0], bg["interval"][1], color="tab:gray", alpha=0.2, label="background population")
    ax.set_ylabel("similarity")
    ax.set_xlabel("declared standoff d (m)")
    ax.legend(fontsize=6)
    fig.tight_layout()
    out = Path(path)
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return out
