"""Face-verification evaluation (``igate eval faces``): scores, error rates, Table IV, figures.

Pipeline
--------
1. **Acquire + embed** every probe (an image file, or a frame of a video): MediaPipe
   full-range detection, the ``max_faces`` largest faces, the configured crop, the
   embedder.  Runs in ``workers`` spawned processes with a rich progress bar, and
   caches per-image embeddings on disk (:mod:`igate.analysis.faces.cache`) so a rerun is
   instant.  A probe with no face (or no croppable face) is a **failure to acquire**
   (FTA), counted apart from comparison errors.
2. **Template**: the enrolment probes (the operator's first ``enrol_n`` acceptable
   probes: one face, min size/score, sharpness -- the rules of ``enrol()``), or the
   head of the positives when no enrolment source is given (those are then excluded
   from the genuine scores).  It exists only in memory during the evaluation.
3. **Scores**: S = the highest cosine over the probe's embedded faces (as the gate
   does).  Genuine = positives, impostor = negatives.
4. **Metrics** (ISO/IEC 19795-1 wording: FMR/FNMR are comparison-level, FRR adds FTA):
   EER and its threshold; FNMR at FMR 1e-2 / 1e-3 / 1e-4 where the impostor count
   resolves it (n >= 1/FMR), with Wilson intervals; FMR/FNMR at the deployed tau_on;
   the paper's Table IV (per frame and through the deployed gate, at the EER threshold
   and at the deployed one); the hysteresis cost; the EER threshold against a growing
   negative set (prefixes in the given order, the paper's Fig. 4).

Gate replay: positives (then negatives) are replayed in order through
:class:`~igate.identity.gate.SchmittGate` -- video frames at their own timestamps,
still images at ``still_period_s`` apart (0.25 s: about the paper's face-detection
rate, faces every 4th of ~15 consumed frames/s).  An FTA probe is a frame with no
scored crop.  At the EER threshold the gate uses tau_off = tau_EER - (tau_on - tau_off).

Optional sections (``evaluate_faces`` keywords, ``igate eval faces`` options):

* ``background`` -- person-free frames -> the background population
  (:mod:`igate.analysis.faces.background`) and the share of genuine/impostor scores in it;
* ``sweep`` -- a cued distance sweep -> per-mark authorization, box size, background
  share, the envelope and the standoff calibration (:mod:`igate.analysis.faces.sweep`, Fig. 3);
* ``runs`` -- recorded runs with the operator present -> per-frame vs through-the-gate
  FRR from the logged scores (:mod:`igate.analysis.faces.run_eval`);
* ``subjects`` -- folder names label subjects -> a bootstrap over subjects
  (:mod:`igate.analysis.faces.bootstrap`).
Their Table IV rows are appended to ``table_iv``.
"""

from __future__ import annotations

import json
import math
import os
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from igate.analysis.faces.cache import CachedFaces, EmbeddingCache, file_sha256
from igate.config import Config
from igate.identity.embedder import EmbedderSpec, IdentityError
from igate.identity.enrol import Template
from igate.identity.gate import SchmittGate, ScoredCrop

IMAGE_EXTS = {".jpg", ".jpeg", ".png", ".bmp", ".webp", ".tif", ".tiff"}
VIDEO_EXTS = {".mp4", ".avi", ".mov", ".mkv", ".h264", ".264", ".webm"}
FMR_TARGETS = (1e-2, 1e-3, 1e-4)


class EvaluationError(IdentityError):
    """Bad evaluation input (missing source, no faces to enrol, empty score set)."""


@dataclass(frozen=True)
class Item:
    """One probe: an image file, or frame ``frame_index`` (at ``t_s``) of a video."""

    path: str
    frame_index: int | None = None
    t_s: float | None = None

    @property
    def label(self) -> str:
        return self.path if self.frame_index is None else f"{self.path}#f{self.frame_index}"


def _video_items(path: Path, *, frame_step: int, max_frames: int | None) -> list[Item]:
    """Frames of a video from its packets (no decoding: one packet per frame for H.264
    in MP4/MKV; sorted by pts = presentation order, the order ``decode`` yields)."""
    import av

    try:
        with av.open(str(path)) as c:
            stream = c.streams.video[0]
            tb = float(stream.time_base) if stream.time_base else 1.0 / 25
            pts = sorted(p.pts for p in c.demux(stream) if p.pts is not None and p.size > 0)
    except (av.FFmpegError, IndexError) as exc:
        raise EvaluationError(f"cannot read video {path}: {exc}") from exc
    if not pts:
        raise EvaluationError(f"video {path} has no frames")
    t0 = pts[0]
    items = [Item(str(path), i, (p - t0) * tb) for i, p in enumerate(pts) if i % frame_step == 0]
    return items[:max_frames] if max_frames is not None else items


def collect_items(source: str | Path | Sequence[str | Path], *, frame_step: int = 1, max_frames: int | None = None) -> list[Item]:
    """Probes of a source: a folder (images, recursively, sorted), an image, a video
    (every ``frame_step``-th frame), or a list of those (concatenated in order)."""
    if isinstance(source, (list, tuple)):
        out: list[Item] = []
        for s in source:
            out += collect_items(s, frame_step=frame_step, max_frames=max_frames)
        return out
    p = Path(source)
    if p.is_dir():
        return [Item(str(f)) for f in sorted(p.rglob("*")) if f.suffix.lower() in IMAGE_EXTS and f.is_file()]
    if p.is_file() and p.suffix.lower() in IMAGE_EXTS:
        return [Item(str(p))]
    if p.is_file() and p.suffix.lower() in VIDEO_EXTS:
        return _video_items(p, frame_step=max(1, int(frame_step)), max_frames=max_frames)
    if not p.exists():
        raise EvaluationError(f"evaluation source {p} does not exist")
    raise EvaluationError(
        f"evaluation source {p}: expected a folder of images, an image ({', '.join(sorted(IMAGE_EXTS))}) "
        f"or a video ({', '.join(sorted(VIDEO_EXTS))})"
    )


# --------------------------------------------------------------------------- embedding (workers)

_STATE: dict[str, Any] = {}


def _init_worker(spec: EmbedderSpec, detector_kwargs: dict[str, Any], max_faces: int) -> None:
    from igate.perception.faces import FaceDetector

    _STATE["embedder"] = spec.build()
    _STATE["detector"] = FaceDetector(**detector_kwargs)
    _STATE["max_faces"] = int(max_faces)


def _faces_of_image(image_bgr: np.ndarray) -> CachedFaces:
    import cv2

    from igate.identity.align import sharpness_laplacian_var
    from igate.identity.embedder import CropError
    from igate.perception.types import Frame

    emb = _STATE["embedder"]
    dets = _STATE["detector"].detect(Frame(seq=0, image_bgr=image_bgr, t_rx=0.0, t_decoded=0.0, decode_ms=0.0))
    dets = sorted(dets, key=lambda d: d.area_frac, reverse=True)[: _STATE["max_faces"]]
    rgb = cv2.cvtColor(image_bgr, cv2.COLOR_BGR2RGB)
    chips, boxes, scores, sharp = [], [], [], []
    for d in dets:
        try:
            chip = emb.prepare(rgb, d)
        except CropError:
            continue
        chips.append(chip)
        boxes.append(tuple(float(v) for v in d.box_px))
        scores.append(float(d.score))
        sharp.append(sharpness_laplacian_var(chip))
    e = emb.embed_chips(np.stack(chips)) if chips else np.zeros((0, emb.dim), np.float32)
    return CachedFaces(e, tuple(boxes), tuple(scores), tuple(sharp), n_detected=len(dets))


def _process_task(task: tuple[str, list[tuple[int, int | None]]]) -> list[tuple[int, CachedFaces | str]]:
    """(path, [(result slot, frame index or None)]) -> [(slot, faces or an error text)]."""
    import cv2

    path, wanted = task
    out: list[tuple[int, CachedFaces | str]] = []
    if wanted and wanted[0][1] is None:
        for slot, _ in wanted:
            img = cv2.imread(path, cv2.IMREAD_COLOR)
            out.append((slot, f"unreadable image {path}") if img is None else (slot, _faces_of_image(img)))
        return out
    import av

    by_index = {fi: slot for slot, fi in wanted}
    last = max(by_index)
    with av.open(path) as c:
        for i, fr in enumerate(c.decode(video=0)):
            if i in by_index:
                out.append((by_index[i], _faces_of_image(fr.to_ndarray(format="bgr24"))))
            if i >= last:
                break
    return out


@dataclass
class Probe:
    item: Item
    faces: CachedFaces | None  # None: unreadable
    error: str | None = None

    @property
    def acquired(self) -> bool:
        return self.faces is not None and self.faces.acquired


def image_key(item: Item, hashes: dict[str, str]) -> str:
    if item.path not in hashes:
        hashes[item.path] = file_sha256(item.path)
    h = hashes[item.path]
    return h if item.frame_index is None else f"{h}#f{item.frame_index}"


def embed_items(
    items: Sequence[Item],
    spec: EmbedderSpec,
    *,
    cache_dir: str | Path | None,
    detector_kwargs: dict[str, Any] | None = None,
    max_faces: int = 2,
    workers: int = 2,
    progress: bool = True,
    chunk: int = 8,
) -> tuple[list[Probe], dict[str, int]]:
    """Probes for ``items`` (cache first, then ``workers`` spawned processes).

    Returns (probes in item order, counters {'cached', 'computed'}).
    """
    detector_kwargs = dict(detector_kwargs or {"model_selection": 1, "min_detection_confidence": 0.5})
    detector_id = "mp_face_full" if detector_kwargs.get("model_selection", 1) == 1 else "mp_face_short"
    detector_id += f"@{detector_kwargs.get('min_detection_confidence', 0.5):g}/max{max_faces}"
    embedder_id = embedder_id_of(spec)
    cache = EmbeddingCache(cache_dir) if cache_dir is not None else None
    hashes: dict[str, str] = {}
    keys = [image_key(it, hashes) for it in items]
    results: list[Probe | None] = [None] * len(items)
    missing: list[int] = []
    # The same image/frame may appear more than once (e.g. a video that is both the
    # enrolment source and a sweep mark): compute it once, then fan out to every slot.
    twins: dict[str, list[int]] = {}
    for i, (it, key) in enumerate(zip(items, keys)):
        if key in twins:
            twins[key].append(i)
            continue
        twins[key] = [i]
        hit = cache.get(key, embedder_id=embedder_id, crop=spec.crop, detector_id=detector_id) if cache is not None else None
        if hit is not None:
            results[i] = Probe(it, hit)
        else:
            missing.append(i)
    counters = {"cached": len(twins) - len(missing), "computed": 0}
    # tasks: images in chunks; a video's missing frames split across the workers
    tasks: list[tuple[str, list[tuple[int, int | None]]]] = []
    by_video: dict[str, list[tuple[int, int | None]]] = {}
    img_batch: list[int] = []
    for i in missing:
        it = items[i]
        if it.frame_index is None:
            img_batch.append(i)
        else:
            by_video.setdefault(it.path, []).append((i, it.frame_index))
    for j in range(0, len(img_batch), chunk):
        for i in img_batch[j : j + chunk]:
            tasks.append((items[i].path, [(i, None)]))
    n_split = max(1, workers)
    for path, frames in by_video.items():
        per = max(1, math.ceil(len(frames) / n_split))
        for j in range(0, len(frames), per):
            tasks.append((path, frames[j : j + per]))

    def store(done: list[tuple[int, CachedFaces | str]]) -> None:
        rows = []
        for slot, res in done:
            if isinstance(res, str):
                results[slot] = Probe(items[slot], None, error=res)
            else:
                results[slot] = Probe(items[slot], res)
                rows.append((keys[slot], res))
        counters["computed"] += len(done)
        if cache is not None and rows:
            cache.put_many(rows, embedder_id=embedder_id, crop=spec.crop, detector_id=detector_id)

    if tasks:
        from rich.progress import Progress

        with Progress(disable=not progress, transient=True) as bar:
            job = bar.add_task(f"embedding {len(missing)} probes ({embedder_id})", total=len(missing))
            if workers <= 1:
                _init_worker(spec, detector_kwargs, max_faces)
                for t in tasks:
                    done = _process_task(t)
                    store(done)
                    bar.advance(job, len(done))
            else:
                import multiprocessing as mp

                with ProcessPoolExecutor(
                    max_workers=workers,
                    mp_context=mp.get_context("spawn"),
                    initializer=_init_worker,
                    initargs=(spec, detector_kwargs, max_faces),
                ) as pool:
                    futs = [pool.submit(_process_task, t) for t in tasks]
                    for fut in as_completed(futs):
                        done = fut.result()
                        store(done)
                        bar.advance(job, len(done))
    if cache is not None:
        cache.close()
    for key, slots in twins.items():
        first = results[slots[0]]
        for i in slots[1:]:
            results[i] = None if first is None else Probe(items[i], first.faces, first.error)
    if any(p is None for p in results):  # a worker returned fewer frames than asked (e.g. a short video)
        lost = [items[i].label for i, p in enumerate(results) if p is None]
        raise EvaluationError(f"could not read {len(lost)} probe(s), e.g. {lost[:3]}")
    return [p for p in results if p is not None], counters


def embedder_id_of(spec: EmbedderSpec) -> str:
    """The id the spec's embedder will report, without loading the network."""
    if spec.kind == "dlib":
        return "dlib_resnet_v1/" + ("aligned5" if spec.crop == "aligned" else f"padded{spec.padded_margin:g}")
    from igate.identity.onnx_embedder import sha256_file

    try:
        digest = sha256_file(Path(spec.model_path).expanduser())
    except OSError as exc:
        raise EvaluationError(f"cannot read ONNX model {spec.model_path}: {exc}") from exc
    return f"arcface_onnx:{digest[:16]}/" + ("aligned" if spec.crop == "aligned" else f"padded{spec.padded_margin:g}")


# --------------------------------------------------------------------------- scoring and metrics


def acceptable_for_enrolment(p: Probe, *, min_face_px: float, min_score: float, min_sharpness: float) -> bool:
    """The enrol() rules on a probe: exactly one face, big, confident, sharp."""
    f = p.faces
    if f is None or f.n_detected != 1 or len(f.embeddings) != 1:
        return False
    _, _, w, h = f.boxes_px[0]
    return min(w, h) >= min_face_px and f.scores[0] >= min_score and f.sharpness[0] >= min_sharpness


def template_of(probes: Sequence[Probe], used: Sequence[int], embedder_id: str) -> Template:
    embs = np.stack([probes[i].faces.embeddings[0] for i in used])  # type: ignore[union-attr]
    return Template.from_embeddings(embs, embedder_id=embedder_id)


def build_template(probes: Sequence[Probe], *, n: int, embedder_id: str, **rules: float) -> tuple[Template, list[int]]:
    """Template from the first ``n`` acceptable probes -> (template, their indices)."""
    used = [i for i, p in enumerate(probes) if acceptable_for_enrolment(p, **rules)][:n]
    if len(used) < n:
        raise EvaluationError(
            f"enrolment: only {len(used)} of the {len(probes)} enrolment probes are acceptable, need {n} "
            f"(identity.enrol_n); enrol from a separate set with --enrol-from DIR|VIDEO, or lower it "
            f"knowingly with --set identity.enrol_n={max(1, len(used))} (the paper enrols from 20 crops)")
    return template_of(probes, used, embedder_id), used


def build_template_from(probes: Sequence[Probe], *, n: int, embedder_id: str,
                        **rules: float) -> tuple[Template, list[int], list[str]]:
    """Template from up to ``n`` acceptable probes of a separate enrolment set, going on past the
    ones it cannot use -> (template, used indices, labels of the probes left out and why)."""
    ok = [i for i, p in enumerate(probes) if acceptable_for_enrolment(p, **rules)]
    ok_set = set(ok)
    skipped = [f"{p.item.label} ({'no face found' if not p.acquired else 'below the enrolment quality rules'})"
               for i, p in enumerate(probes) if i not in ok_set]
    if not ok:
        raise EvaluationError(f"enrolment: none of the {len(probes)} enrolment probes has an acceptable face "
                              f"({'; '.join(skipped[:3])}{' ...' if len(skipped) > 3 else ''})")
    used = ok[:n]
    return template_of(probes, used, embedder_id), used, skipped


def same_images(a: Sequence[Item], b: Sequence[Item]) -> list[str]:
    """Labels of items of ``b`` that are also in ``a`` (same file content and frame), so a genuine
    probe never matches itself in the enrolment set (a self-match scores ~1.0)."""
    hashes: dict[str, str] = {}
    keys = {image_key(it, hashes) for it in a}
    return [it.label for it in b if image_key(it, hashes) in keys]


def probe_score(p: Probe, template: Template) -> float | None:
    """The highest cosine over the probe's faces (None: failure to acquire)."""
    if not p.acquired:
        return None
    return float(np.max(np.atleast_1d(template.cosine(p.faces.embeddings))))  # type: ignore[union-attr]


def _rate(k: int, n: int) -> dict[str, Any]:
    from igate.analysis.stats import wilson_interval

    if n == 0:
        return {"k": 0, "n": 0, "rate": None, "ci95": None}
    lo, hi = wilson_interval(int(k), int(n), confidence=0.95)
    return {"k": int(k), "n": int(n), "rate": k / n, "ci95": [lo, hi]}


def replay_gate(
    scores: Sequence[float | None], times_s: Sequence[float], *, tau_on: float, tau_off: float, k: int, absence_close_s: float
) -> list[bool]:
    """a_t after each probe, replaying the sequence through a SchmittGate (fresh crops)."""
    gate = SchmittGate(tau_on=tau_on, tau_off=tau_off, k=k, max_crop_age_s=1e9, absence_close_s=absence_close_s)
    out = []
    for s, t in zip(scores, times_s):
        out.append(gate.update([] if s is None else [ScoredCrop(s, t)], now=t).authorized)
    return out


def _switches(a: Sequence[bool]) -> int:
    return int(sum(1 for x, y in zip(a, a[1:]) if x != y))


def _times(items: Sequence[Item], still_period_s: float, t0: float = 0.0) -> list[float]:
    """Monotonic replay times: video frames keep their own spacing, anything else
    (stills, a jump to another file) advances by ``still_period_s``."""
    out, t, prev = [], t0, None
    for it in items:
        if prev is not None and it.t_s is not None and prev.t_s is not None and prev.path == it.path and it.t_s > prev.t_s:
            t += it.t_s - prev.t_s
        else:
            t += still_period_s
        out.append(t)
        prev = it
    return out


@dataclass
class FaceEvalReport:
    """Everything ``igate eval faces`` reports (scores and rates only; no embeddings)."""

    embedder_id: str
    tau_on: float
    tau_off: float
    k: int
    n_enrol: int
    counts: dict[str, int]
    fta: dict[str, Any]
    eer: float | None
    eer_threshold: float | None
    fnmr_at_fmr: dict[str, Any]
    at_deployed: dict[str, Any]
    table_iv: list[dict[str, Any]]
    hysteresis: dict[str, Any]
    eer_growth: list[dict[str, Any]]
    cache: dict[str, int]
    background: dict[str, Any] | None = None
    sweep: dict[str, Any] | None = None
    runs: list[dict[str, Any]] = field(default_factory=list)
    bootstrap: dict[str, Any] | None = None
    enrol_skipped: list[str] = field(default_factory=list)  # --enrol-from probes left out, and why
    leave_one_out: dict[str, Any] | None = None  # per-identity counts of an --leave-one-out run
    genuine: list[float] = field(repr=False, default_factory=list)
    impostor: list[float] = field(repr=False, default_factory=list)
    labels: dict[str, list[str]] = field(repr=False, default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d.pop("labels")
        return d

    def summary_lines(self) -> list[str]:
        """A few human-readable lines (the CLI prints them)."""
        pct = lambda x: "n/a" if x is None else f"{100 * x:.2f}%"  # noqa: E731
        out = [f"{self.embedder_id}: EER {pct(self.eer)} at threshold {self.eer_threshold:.4f}; "
               f"deployed tau_on {self.tau_on:.4f}: FMR {pct(self.at_deployed['fmr']['rate'])}, "
               f"FNMR {pct(self.at_deployed['fnmr']['rate'])}",
               f"probes: {self.counts['genuine_scored']} of {self.counts['genuine_probes']} genuine and "
               f"{self.counts['impostor_scored']} of {self.counts['impostor_probes']} impostor scored "
               f"(failure to acquire: genuine {pct(self.fta['genuine']['rate'])}, impostor {pct(self.fta['impostor']['rate'])}); "
               f"accepted at tau_on: {self.at_deployed['fmr']['k']} of {self.counts['impostor_scored']} impostor, "
               f"{self.counts['genuine_scored'] - self.at_deployed['fnmr']['k']} of {self.counts['genuine_scored']} genuine"]
        for label in self.enrol_skipped:
            out.append(f"enrolment: left out {label}")
        if self.background is not None:
            b = self.background
            out.append(f"background: {b['n_scores']} detections on {b['n_frames']} person-free frames"
                       + (f", mean {b['mean']:.3f} sd {b['sd']:.3f}" if b.get("sd") is not None else f" ({b.get('note')})"))
        if self.sweep is not None:
            env, st = self.sweep["envelope_m"], self.sweep["standoff"]
            out.append("sweep: envelope " + (f"{env[0]:g}-{env[1]:g} m" if env else "empty")
                       + (f"; rho*={st['target_area_frac']:g} <-> {st['standoff_m']:.2f} m"
                          f" (median sqrt(rho)*d {st['median_sqrt_rho_d_m']:.3f} m)" if st.get("standoff_m") else ""))
        for r in self.runs:
            out.append(f"run {Path(r['run']).name}: FRR per frame {pct(r['frr_per_frame']['rate'])}, "
                       f"through the gate {pct(r['frr_gate_logged']['rate'])} ({r['n_scored']} scored frames)")
        if self.bootstrap is not None:
            bs = self.bootstrap
            out.append(f"subject bootstrap ({bs['n_subjects']['impostor']} impostor subjects): EER CI95 "
                       f"[{pct(bs['eer']['ci'][0])}, {pct(bs['eer']['ci'][1])}]")
        return out

    def write(self, out_dir: str | Path, *, plots: bool = True) -> list[Path]:
        """report.json, scores.csv, table_iv.md and (plots) det.png, hist.png, eer_growth.png."""
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        files = [out / "report.json", out / "scores.csv", out / "table_iv.md"]
        files[0].write_text(json.dumps(self.to_dict(), indent=2))
        with open(files[1], "w") as fh:
            fh.write("probe,label,score\n")
            for kind, vals in (("genuine", self.genuine), ("impostor", self.impostor)):
                for lab, s in zip(self.labels.get(kind, []), vals):
                    fh.write(f"{json.dumps(lab)},{kind},{s:.6f}\n")
        lines = ["| Condition | Frames | FRR (%) |", "|---|---:|---:|"]
        for r in self.table_iv:
            frr = "n/a" if r["frr"] is None else f"{100 * r['frr']:.1f}"
            lines.append(f"| {r['condition']} | {r['frames']} | {frr} |")
        files[2].write_text("\n".join(lines) + "\n")
        if self.sweep is not None:
            from igate.analysis.faces.sweep import SweepReport, plot_sweep

            sw = SweepReport(**self.sweep)
            files.append(sw.write_csv(out / "sweep.csv"))
            if plots:
                files.append(plot_sweep(sw, out / "sweep.png"))
        if plots and self.genuine and self.impostor:
            files += plot_report(self, out)
        return files


def evaluate_scores(
    genuine_items: Sequence[Item],
    genuine: Sequence[float | None],
    impostor_items: Sequence[Item],
    impostor: Sequence[float | None],
    *,
    tau_on: float,
    tau_off: float,
    k: int = 3,
    absence_close_s: float = 2.0,
    still_period_s: float = 0.25,
    embedder_id: str = "",
    n_enrol: int = 0,
    cache_counts: dict[str, int] | None = None,
) -> FaceEvalReport:
    """All metrics from per-probe scores (None = FTA), in probe order."""
    from igate.analysis import stats

    g = np.array([s for s in genuine if s is not None], dtype=float)
    im = np.array([s for s in impostor if s is not None], dtype=float)
    if len(g) == 0 or len(im) == 0:
        raise EvaluationError(f"need scored genuine and impostor probes, got {len(g)} genuine and {len(im)} impostor")
    fta = {"genuine": _rate(len(genuine) - len(g), len(genuine)), "impostor": _rate(len(impostor) - len(im), len(impostor))}
    e, thr = stats.eer(g, im)
    fnmr_fmr: dict[str, Any] = {}
    for target in FMR_TARGETS:
        r = stats.fnmr_at_fmr(g, im, target)
        if r is None:
            fnmr_fmr[f"{target:g}"] = {"resolved": False, "needs_impostors": int(math.ceil(1 / target)), "have": len(im)}
        else:
            fnmr, t = r
            fnmr_fmr[f"{target:g}"] = {"resolved": True, "threshold": t, **_rate(int(round(fnmr * len(g))), len(g))}
    fm = int(np.sum(im >= tau_on))
    fnm = int(np.sum(g < tau_on))
    fta_g = (len(genuine) - len(g)) / len(genuine)
    fnmr_dep = fnm / len(g)
    at_dep = {
        "fmr": _rate(fm, len(im)),
        "fnmr": _rate(fnm, len(g)),
        # system level: FRR = FTA + (1 - FTA) * FNMR (ISO/IEC 19795-1)
        "frr_system": fta_g + (1 - fta_g) * fnmr_dep,
        "rule_of_three_fmr_bound": (3.0 / len(im)) if fm == 0 else None,
    }
    t_g = _times(genuine_items, still_period_s)
    gap = tau_on - tau_off
    table = []
    for name, t_on in (("EER threshold", thr), ("deployed", tau_on)):
        per = [s is not None and s >= t_on for s in genuine]
        scored = [i for i, s in enumerate(genuine) if s is not None]
        table.append({"condition": f"per frame, tau={t_on:.3f} ({name})", "frames": len(scored), "frr": 1 - float(np.mean([per[i] for i in scored]))})
        a = replay_gate(genuine, t_g, tau_on=t_on, tau_off=t_on - gap, k=k, absence_close_s=absence_close_s)
        table.append({"condition": f"through the gate, tau_on={t_on:.3f} tau_off={t_on - gap:.3f} ({name})", "frames": len(scored), "frr": 1 - float(np.mean([a[i] for i in scored]))})
    # hysteresis cost on the deployed thresholds
    a_g = replay_gate(genuine, t_g, tau_on=tau_on, tau_off=tau_off, k=k, absence_close_s=absence_close_s)
    p_g = [s is not None and s >= tau_on for s in genuine]
    t_i = _times(impostor_items, still_period_s)
    a_i = replay_gate(impostor, t_i, tau_on=tau_on, tau_off=tau_off, k=k, absence_close_s=absence_close_s)
    p_i = [s is not None and s >= tau_on for s in impostor]
    # handover: the operator's sequence, then the impostors' (operator walks off, impostor walks in)
    t_h = t_g + [t_g[-1] + still_period_s + t for t in _times(impostor_items, still_period_s)]
    a_h = replay_gate(list(genuine) + list(impostor), t_h, tau_on=tau_on, tau_off=tau_off, k=k, absence_close_s=absence_close_s)
    ng = max(1, len(genuine) - 1)
    hyst = {
        "mode_switches_per_100_genuine_frames": {"gate": 100 * _switches(a_g) / ng, "per_frame": 100 * _switches(p_g) / ng},
        "impostor_frames_authorized": {"gate": _rate(sum(a_i), len(impostor)), "per_frame": _rate(sum(p_i), len(impostor))},
        "handover_impostor_frames_authorized": int(sum(a_h[len(genuine):])),
    }
    growth = []
    im_seq = [s for s in impostor if s is not None]
    sizes = sorted({n for n in (10, 20, 50, 100, 200, 500, 1000, 2000, 5000, 10000, len(im_seq)) if 2 <= n <= len(im_seq)})
    for n in sizes:
        ge, gt = stats.eer(g, np.array(im_seq[:n]))
        growth.append({"n_impostor": n, "eer": ge, "threshold": gt})
    return FaceEvalReport(
        embedder_id=embedder_id,
        tau_on=tau_on,
        tau_off=tau_off,
        k=k,
        n_enrol=n_enrol,
        counts={"genuine_probes": len(genuine), "genuine_scored": len(g), "impostor_probes": len(impostor), "impostor_scored": len(im)},
        fta=fta,
        eer=e,
        eer_threshold=thr,
        fnmr_at_fmr=fnmr_fmr,
        at_deployed=at_dep,
        table_iv=table,
        hysteresis=hyst,
        eer_growth=growth,
        cache=dict(cache_counts or {}),
        genuine=[float(s) for s in g],
        impostor=[float(s) for s in im],
        labels={
            "genuine": [it.label for it, s in zip(genuine_items, genuine) if s is not None],
            "impostor": [it.label for it, s in zip(impostor_items, impostor) if s is not None],
        },
    )


def config_of(cfg: Config | None, where: str) -> Config:
    """``cfg``, or the paper's defaults for None; anything else (a section such as an
    IdentityConfig) is a caller's mistake, named here rather than as an AttributeError later."""
    if cfg is None:
        return Config()
    if not isinstance(cfg, Config):
        raise TypeError(f"{where}: cfg must be an igate.config.Config (or None), got {type(cfg).__name__}")
    return cfg


def evaluate_faces(
    positives: str | Path | Sequence[str | Path],
    negatives: str | Path | Sequence[str | Path],
    *,
    enrol_source: str | Path | Sequence[str | Path] | None = None,
    cfg: Config | None = None,
    cache_dir: str | Path | None = None,
    workers: int | None = None,
    frame_step: int = 1,
    progress: bool = True,
    still_period_s: float = 0.25,
    background: str | Path | Sequence[str | Path] | None = None,
    background_z: float = 1.96,
    sweep: str | Path | None = None,
    sweep_min_rate: float = 0.8,
    sweep_max_fta: float = 0.5,
    runs: Sequence[str | Path] = (),
    subjects: bool = False,
    n_boot: int = 1000,
) -> FaceEvalReport:
    """Evaluate the configured embedder on operator positives vs impostor negatives.

    ``cfg``: the Config (``identity``; the sweep's rho* comes from its
    ``control.follow_target_area_frac``); default: the paper's defaults (dlib).
    ``background``/``sweep``/``runs``/``subjects``: the optional sections of the module
    docstring.
    """
    cfg = config_of(cfg, "evaluate_faces")
    ident, control = cfg.identity, cfg.control
    spec = EmbedderSpec.from_config(ident)
    tau_on, tau_off = ident.thresholds()
    n_workers = workers if workers is not None else max(1, min(2, os.cpu_count() or 1))
    common = dict(cache_dir=cache_dir, max_faces=ident.max_faces_embedded, workers=n_workers, progress=progress)
    pos_items = collect_items(positives, frame_step=frame_step)
    neg_items = collect_items(negatives, frame_step=frame_step)
    enr_items = collect_items(enrol_source, frame_step=frame_step) if enrol_source is not None else []
    bg_items = collect_items(background, frame_step=frame_step) if background is not None else []
    if background is not None and not bg_items:
        raise EvaluationError(f"background source {background}: no person-free frames found")
    marks = []
    if sweep is not None:
        from igate.analysis.faces.sweep import load_sweep

        marks = load_sweep(sweep, frame_step=frame_step)
    sweep_items = [it for m in marks for it in m.items]
    run_evals_in = [Path(r) for r in runs]
    if run_evals_in:  # validate before the (possibly long) embedding, not after it
        from igate.analysis.faces.run_eval import RunEvaluationError, run_thresholds
        from igate.runlog.reader import load_run
        from igate.runlog.writer import RunLogError

        for r in run_evals_in:
            try:
                run_thresholds(load_run(r).manifest, r)
            except RunLogError as exc:
                raise RunEvaluationError(f"--run {r}: {exc}") from None
    if not pos_items or not neg_items:
        empty, what = (positives, "positives") if not pos_items else (negatives, "negatives")
        raise EvaluationError(f"no probes: {len(pos_items)} positives, {len(neg_items)} negatives; {what} "
                              f"{', '.join(map(str, empty))}: expected images, a folder of images or a video")
    if enrol_source is None and len(pos_items) <= ident.enrol_n:
        # checked before the (long: ~0.1 s per face) embedding, not after it
        raise EvaluationError(
            f"--positives give {len(pos_items)} image(s); enrolling from their head needs identity.enrol_n = "
            f"{ident.enrol_n} acceptable ones plus at least one genuine probe: enrol from a separate set with "
            f"--enrol-from DIR|VIDEO, or lower it knowingly with --set identity.enrol_n=K (the paper enrols from 20), "
            f"or use --leave-one-out on a folder of identity folders")
    if enr_items:
        dup = same_images(enr_items, pos_items)
        if dup:
            raise EvaluationError(
                f"{len(dup)} of the --positives are also --enrol-from images (e.g. {dup[0]}): a probe scored "
                f"against a template made from itself inflates the genuine scores; keep the two sets disjoint")
    groups = [enr_items, pos_items, neg_items, bg_items, sweep_items]
    all_probes, counters = embed_items([it for g in groups for it in g], spec, **common)
    split, at = [], 0
    for g in groups:
        split.append(all_probes[at : at + len(g)])
        at += len(g)
    enr, pos, neg, bg, sw = split
    rules = dict(min_face_px=ident.enrol_min_face_px, min_score=ident.enrol_min_score, min_sharpness=ident.enrol_min_sharpness)
    eid = embedder_id_of(spec)
    pos_roots = positives if isinstance(positives, (list, tuple)) else [positives]
    enrol_skipped: list[str] = []
    if enr:
        template, _, enrol_skipped = build_template_from(enr, n=ident.enrol_n, embedder_id=eid, **rules)
    else:
        template, used = build_template(pos, n=ident.enrol_n, embedder_id=eid, **rules)
        cut = used[-1] + 1  # the genuine set starts after the enrolment head
        pos, pos_items = pos[cut:], pos_items[cut:]
    g_scores = [probe_score(p, template) for p in pos]
    i_scores = [probe_score(p, template) for p in neg]
    report = evaluate_scores(
        pos_items,
        g_scores,
        neg_items,
        i_scores,
        tau_on=tau_on,
        tau_off=tau_off,
        k=ident.k,
        absence_close_s=ident.gate_absence_close_s,
        still_period_s=still_period_s,
        embedder_id=eid,
        n_enrol=template.n_samples,
        cache_counts=counters,
    )
    report.enrol_skipped = enrol_skipped
    population = None
    if bg_items:
        from igate.analysis.faces.background import background_population

        population = background_population(bg, template, z=background_z)
        report.background = {
            **population.to_dict(),
            "share_genuine_inside": population.share_inside(report.genuine),
            "share_impostor_inside": population.share_inside(report.impostor),
        }
    if marks:
        from igate.analysis.faces.sweep import observe_marks, summarise_sweep

        per_mark, at = [], 0
        for m in marks:
            per_mark.append(sw[at : at + len(m.items)])
            at += len(m.items)
        obs = observe_marks(marks, per_mark, template, still_period_s=still_period_s)
        srep = summarise_sweep(
            obs, tau_on=tau_on, tau_off=tau_off, k=ident.k, absence_close_s=ident.gate_absence_close_s,
            target_area_frac=control.follow_target_area_frac, background=population,
            min_rate=sweep_min_rate, max_fta=sweep_max_fta,
        )
        report.sweep = srep.to_dict()
        report.table_iv += srep.table_iv
    if run_evals_in:
        from igate.analysis.faces.run_eval import evaluate_run

        for r in run_evals_in:
            extra = [("offline EER threshold", report.eer_threshold)] if report.eer_threshold is not None else []
            rv = evaluate_run(r, extra_thresholds=extra, background=population)
            report.runs.append(rv.to_dict())
            report.table_iv += rv.table_iv()
    if subjects:
        from igate.analysis.faces.bootstrap import subject_bootstrap, subjects_from_folders

        neg_roots = negatives if isinstance(negatives, (list, tuple)) else [negatives]
        report.bootstrap = subject_bootstrap(
            g_scores, subjects_from_folders(pos_items, pos_roots), i_scores, subjects_from_folders(neg_items, neg_roots),
            tau_on=tau_on, n_boot=n_boot,
        )
    return report


# --------------------------------------------------------------------------- figures


def plot_report(report: FaceEvalReport, out_dir: str | Path) -> list[Path]:
    """det.png (FNMR vs FMR, log axes), hist.png (scores + thresholds), eer_growth.png."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from igate.analysis import stats

    out = Path(out_dir)
    g, im = np.array(report.genuine), np.array(report.impostor)
    files = []
    fmr, fnmr, _ = stats.det_curve(g, im)
    floor_fmr, floor_fnmr = 0.5 / len(im), 0.5 / len(g)  # zero rates drawn at half a count
    fig, ax = plt.subplots(figsize=(4.5, 4))
    ax.step(np.maximum(fmr, floor_fmr), np.maximum(fnmr, floor_fnmr), where="post")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("FMR")
    ax.set_ylabel("FNMR")
    ax.set_title(f"DET, {report.embedder_id}\nEER {100 * (report.eer or 0):.2f}% (n_g={len(g)}, n_i={len(im)})", fontsize=8)
    ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    files.append(out / "det.png")
    fig.savefig(files[-1], dpi=120)
    plt.close(fig)
    fig, ax = plt.subplots(figsize=(5, 3.2))
    bins = np.linspace(min(g.min(), im.min()), max(g.max(), im.max()), 50)
    ax.hist(im, bins=bins, alpha=0.6, label=f"impostor (n={len(im)})", density=True)
    ax.hist(g, bins=bins, alpha=0.6, label=f"genuine (n={len(g)})", density=True)
    for x, lab, st in ((report.tau_on, "tau_on", "-"), (report.tau_off, "tau_off", ":"), (report.eer_threshold, "EER thr", "--")):
        if x is not None:
            ax.axvline(x, color="k", linestyle=st, linewidth=1, label=f"{lab} {x:.3f}")
    ax.set_xlabel("cosine similarity to the template")
    ax.legend(fontsize=7)
    fig.tight_layout()
    files.append(out / "hist.png")
    fig.savefig(files[-1], dpi=120)
    plt.close(fig)
    fig, ax = plt.subplots(figsize=(5, 3.2))
    if report.eer_growth:
        n = [r["n_impostor"] for r in report.eer_growth]
        ax.plot(n, [r["threshold"] for r in report.eer_growth], "o-", label="EER threshold")
        ax2 = ax.twinx()
        ax2.plot(n, [100 * r["eer"] for r in report.eer_growth], "s--", color="tab:red", label="EER (%)")
        ax2.set_ylabel("EER (%)")
        ax.set_xscale("log")
    ax.set_xlabel("negative set size")
    ax.set_ylabel("EER threshold")
    fig.tight_layout()
    files.append(out / "eer_growth.png")
    fig.savefig(files[-1], dpi=120)
    plt.close(fig)
    return files
