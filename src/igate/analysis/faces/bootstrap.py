"""Bootstrap over subjects: confidence intervals that respect shared images.

Every impostor probe is compared with the same template, and one subject's images
(the same face, lighting, camera) are far from independent: a Wilson interval that
treats 13,410 images as 13,410 independent trials is too narrow when they come from
a few thousand people.  The resampling unit is therefore the **subject**: each
replicate draws as many subjects as there are, with replacement, per side, and
recomputes the statistic over all of the drawn subjects' scores (percentile
interval, deterministic for a seed).

Statistics: EER (and its threshold), FMR at tau_on, FNMR at tau_on.  A side with a
single subject (the usual genuine side: one enrolled operator) cannot be resampled
over subjects -- it is held fixed and flagged, and FNMR then gets no subject
interval (its between-subject variation is not estimable from one person).

Subject labels come from folder names (``subjects_from_folders``): the first path
component under the source folder (``lfw/Aaron_Eckhart/x.jpg`` -> ``Aaron_Eckhart``),
a video's file name, or an image given directly its own stem.  Only use this where
folder names *are* people (LFW's layout); HaGRID's sample folders are gesture names.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Sequence

import numpy as np

from igate.analysis.faces.evaluate import EvaluationError, Item


def subjects_from_folders(items: Sequence[Item], roots: Sequence[str | Path]) -> list[str]:
    """A subject label per item (see the module docstring); ``roots`` are the sources the
    items were collected from (a folder, a video or an image each)."""
    rs = [Path(r).resolve() for r in roots]
    out = []
    for it in items:
        p = Path(it.path).resolve()
        label = None
        for r in rs:
            if r.is_dir():
                try:
                    rel = p.relative_to(r)
                except ValueError:
                    continue
                label = f"{r.name}/{rel.parts[0]}" if len(rel.parts) > 1 else f"{r.name}/{p.stem}"
                break
            if r == p:
                label = p.name if it.frame_index is not None else p.stem
                break
        out.append(label if label is not None else p.stem)
    return out


def _groups(scores: Sequence[float | None], subjects: Sequence[str], side: str) -> list[np.ndarray]:
    if len(scores) != len(subjects):
        raise EvaluationError(f"{side}: {len(scores)} scores but {len(subjects)} subject labels")
    by: dict[str, list[float]] = {}
    for s, lab in zip(scores, subjects):
        if s is not None:
            by.setdefault(lab, []).append(float(s))
    if not by:
        raise EvaluationError(f"{side}: no scored probe to bootstrap")
    return [np.asarray(v) for _, v in sorted(by.items())]


def _ci(x: np.ndarray, confidence: float) -> list[float]:
    a = 1.0 - confidence
    lo, hi = np.quantile(x, [a / 2, 1 - a / 2])
    return [float(lo), float(hi)]


def subject_bootstrap(
    genuine: Sequence[float | None],
    genuine_subjects: Sequence[str],
    impostor: Sequence[float | None],
    impostor_subjects: Sequence[str],
    *,
    tau_on: float,
    n_boot: int = 1000,
    seed: int = 0,
    confidence: float = 0.95,
) -> dict[str, Any]:
    """Subject-level percentile intervals for EER, FMR(tau_on), FNMR(tau_on).

    ``None`` scores (failures to acquire) are skipped.  Also returns the naive
    per-image Wilson intervals, for comparison.
    """
    from igate.analysis import stats

    if int(n_boot) < 1:
        raise EvaluationError(f"n_boot must be >= 1, got {n_boot}")
    gg = _groups(genuine, genuine_subjects, "genuine")
    ig = _groups(impostor, impostor_subjects, "impostor")
    g_all, i_all = np.concatenate(gg), np.concatenate(ig)
    e0, t0 = stats.eer(g_all, i_all)
    rng = np.random.default_rng(seed)
    resample_g = len(gg) >= 2
    # FMR/FNMR per replicate from per-subject counts (vectorised over replicates)
    i_hits = np.array([np.sum(v >= tau_on) for v in ig], float)
    i_n = np.array([v.size for v in ig], float)
    g_miss = np.array([np.sum(v < tau_on) for v in gg], float)
    g_n = np.array([v.size for v in gg], float)
    wi = rng.multinomial(len(ig), np.full(len(ig), 1.0 / len(ig)), size=int(n_boot)).astype(float)
    wg = (rng.multinomial(len(gg), np.full(len(gg), 1.0 / len(gg)), size=int(n_boot)).astype(float)
          if resample_g else np.ones((int(n_boot), len(gg))))
    fmr_b = (wi @ i_hits) / (wi @ i_n)
    fnmr_b = (wg @ g_miss) / (wg @ g_n)
    eers, thrs = np.empty(int(n_boot)), np.empty(int(n_boot))
    for b in range(int(n_boot)):
        gi = np.repeat(np.arange(len(gg)), wg[b].astype(int))
        ii = np.repeat(np.arange(len(ig)), wi[b].astype(int))
        eb, tb = stats.eer(np.concatenate([gg[j] for j in gi]), np.concatenate([ig[j] for j in ii]))
        eers[b], thrs[b] = eb, tb
    fm, fnm = int(np.sum(i_all >= tau_on)), int(np.sum(g_all < tau_on))
    return {
        "n_boot": int(n_boot),
        "seed": int(seed),
        "confidence": confidence,
        "n_subjects": {"genuine": len(gg), "impostor": len(ig)},
        "genuine_resampled": resample_g,
        "tau_on": float(tau_on),
        "eer": {"value": e0, "ci": _ci(eers, confidence)},
        "eer_threshold": {"value": t0, "ci": _ci(thrs, confidence)},
        "fmr": {"value": fm / i_all.size, "ci": _ci(fmr_b, confidence),
                "wilson_per_image": list(stats.wilson_interval(fm, int(i_all.size), confidence=confidence))},
        "fnmr": {"value": fnm / g_all.size, "ci": _ci(fnmr_b, confidence) if resample_g else None,
                 "wilson_per_image": list(stats.wilson_interval(fnm, int(g_all.size), confidence=confidence)),
                 "note": None if resample_g else "one genuine subject: held fixed, no between-subject interval"},
    }
