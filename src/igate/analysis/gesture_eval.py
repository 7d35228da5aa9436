"""The paper's gesture evaluation (§V-A/B): three protocols, each stricter than the last.

1. **Within session** -- a stratified random 75/25 split of one session (seed 42), and the
   sampling-density curve (100, 250, 400 frames retained per class).  Near-duplicate
   frames of a continuous recording land on both sides of a random split, so this
   protocol measures the recording more than the classifier (the paper: 0.997 on A).
2. **Held-out session** -- leave-one-session-out (grouped K-fold with K = #sessions), the
   ordered-pair transfer matrix (train on one session, test on another), the pairs
   grouped by which capture factor changes (neither / background / illumination /
   both) with an exact permutation test between the two single-factor groups, and the
   hand-scale overlap: the share of the test session's palm-length distribution inside
   the training session's 5th-95th percentile range, with its Pearson r against
   transfer (the paper: r = 0.76 over 12 pairs).
3. **Operational / cued holds** -- per-frame records from a cued capture (cue a class,
   5 s to form it, record 6 s; 42 holds = 6 rounds x 7 classes in random order), scored
   per frame and per hold (majority vote), with per-class recall (unconditioned and
   conditioned on detection), precision, F1, detection rate, Wilson intervals and a
   hold-clustered bootstrap (:func:`score_cued_holds`).

Plus the paper's two diagnostics: per-digit extension / palm length by (cue, prediction)
("vocabulary packing", :func:`extension_by_cue_prediction`) and the per-class share of an
accuracy gap between two classifiers ("82% from FORWARD and BACK",
:func:`accuracy_gap_shares`).

The functions work on arrays and :class:`EvalSession`; :func:`run_gesture_eval` is the
file-level entry point behind ``igate eval gesture`` and writes JSON, Markdown and PNGs
(``igate.analysis.gesture_eval_report``).  All randomness is seeded; the same inputs give
the same numbers.
"""

from __future__ import annotations

import csv
import itertools
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from igate.analysis import stats
from igate.errors import UserError
from igate.gesture import features as feat
from igate.gesture.labels import GESTURES, NONE, OTHER, TRAIN_LABELS

__all__ = [
    "GestureEvalError",
    "EvalSession",
    "fit_classifier",
    "within_session",
    "sampling_density",
    "leave_one_session_out",
    "transfer_matrix",
    "factor_changed",
    "factor_analysis",
    "hand_scale_overlap",
    "evaluate_sessions",
    "Hold",
    "cued_hold_schedule",
    "HoldRecords",
    "load_hold_records",
    "score_cued_holds",
    "digit_extension",
    "extension_by_cue_prediction",
    "accuracy_gap_shares",
    "run_gesture_eval",
]

SCHEMA = "igate.gesture_eval/1"
FACTORS: tuple[str, ...] = ("neither", "background", "illumination", "both")
DENSITY_PER_CLASS: tuple[int, ...] = (100, 250, 400)  # the paper's sampling-density points
COMPARE_VARIANTS: tuple[str, ...] = ("image", "scale_invariant")


class GestureEvalError(UserError, ValueError):
    """Unusable evaluation input (names the session/file and what was expected)."""


# --------------------------------------------------------------------------- sessions


@dataclass(frozen=True)
class EvalSession:
    """One capture session as the evaluation needs it.

    ``landmarks`` (n, 21, 3) MediaPipe-normalised; ``labels`` (n,) gesture names;
    ``handedness`` one string or one per frame; ``meta`` carries at least
    ``background`` and ``illumination`` for the factor analysis; ``image_wh_px`` is
    needed by the ``kinivi2d`` variant and by pixel-space digit extension.
    """

    name: str
    landmarks: np.ndarray
    labels: np.ndarray
    handedness: Any = "Right"
    meta: Mapping[str, Any] = field(default_factory=dict)
    image_wh_px: tuple[int, int] | None = None

    def __post_init__(self) -> None:
        lms = np.asarray(self.landmarks, dtype=np.float64)
        if lms.ndim != 3 or lms.shape[1:] != (21, 3):
            raise GestureEvalError(f"session {self.name!r}: landmarks must be (n, 21, 3); got {lms.shape}")
        if lms.shape[0] == 0:
            raise GestureEvalError(f"session {self.name!r} is empty (no usable frames)")
        labels = _as_label_array(self.labels, where=f"session {self.name!r}")
        if labels.shape[0] != lms.shape[0]:
            raise GestureEvalError(
                f"session {self.name!r}: {labels.shape[0]} labels for {lms.shape[0]} landmark rows"
            )
        object.__setattr__(self, "landmarks", lms)
        object.__setattr__(self, "labels", labels)

    @property
    def n(self) -> int:
        return int(self.labels.shape[0])

    @property
    def is_2d(self) -> bool:
        """True for x/y-only data (kinivi imports): z is NaN."""
        return bool(np.isnan(self.landmarks[:, :, 2]).any())

    def features(self, variant: str, *, mirror_left: bool = False) -> np.ndarray:
        try:
            return feat.features_matrix(
                variant, self.landmarks, self.handedness, mirror_left, image_wh_px=self.image_wh_px
            )
        except feat.FeatureError as e:
            raise GestureEvalError(f"session {self.name!r}, variant {variant!r}: {e}") from None

    def palm_lengths(self) -> np.ndarray:
        """Per-frame hand scale (wrist -> middle MCP, normalised image units)."""
        return np.array([feat.palm_length(lm) for lm in self.landmarks])

    def subset(self, idx: np.ndarray) -> "EvalSession":
        hand = self.handedness
        if not isinstance(hand, str):
            hand = np.asarray(hand)[idx]
        return EvalSession(self.name, self.landmarks[idx], self.labels[idx], hand, self.meta, self.image_wh_px)

    @classmethod
    def from_dataset(cls, session: Any, *, name: str | None = None) -> "EvalSession":
        """Adapt an ``igate.gesture.dataset.Session``; the name defaults to its ``session_id``."""
        return cls(
            name=name or session.name,
            landmarks=session.landmarks,
            labels=session.labels,
            handedness=session.handedness,
            meta=dict(session.meta),
            image_wh_px=session.image_wh_px,
        )


def _as_label_array(labels: Any, *, where: str) -> np.ndarray:
    arr = np.asarray(labels)
    if arr.ndim != 1:
        raise GestureEvalError(f"{where}: labels must be one-dimensional; got shape {arr.shape}")
    if arr.dtype.kind in "iu":  # class indices into GESTURES
        if arr.size and (arr.min() < 0 or arr.max() >= len(GESTURES)):
            raise GestureEvalError(f"{where}: label indices must be in [0, {len(GESTURES) - 1}]")
        return np.array(GESTURES, dtype=object)[arr].astype(str)
    arr = arr.astype(str)
    bad = sorted(set(arr.tolist()) - set(TRAIN_LABELS))
    if bad:
        raise GestureEvalError(f"{where}: unknown gesture label(s) {bad}; expected {', '.join(TRAIN_LABELS)}")
    return arr


def _labels_present(*ys: np.ndarray) -> list[str]:
    """The vocabulary order, restricted to labels that occur (OTHER last when present)."""
    seen = set().union(*[set(np.asarray(y).astype(str).tolist()) for y in ys])
    return [c for c in TRAIN_LABELS if c in seen]


def macro_f1(conf: np.ndarray) -> float:
    """Unweighted mean F1 over the rows (true classes) of a square confusion matrix.

    A class never predicted and never true does not occur in ``conf``'s labels; a true
    class never predicted has F1 0 (scikit-learn's ``zero_division=0``).
    """
    m = np.asarray(conf, dtype=float)
    tp = np.diag(m)
    prec_den, rec_den = m.sum(axis=0), m.sum(axis=1)
    f1 = []
    for i in range(m.shape[0]):
        if rec_den[i] == 0:
            continue
        p = tp[i] / prec_den[i] if prec_den[i] else 0.0
        r = tp[i] / rec_den[i]
        f1.append(2 * p * r / (p + r) if p + r > 0 else 0.0)
    return float(np.mean(f1)) if f1 else float("nan")


# --------------------------------------------------------------------------- classifier


def fit_classifier(X: np.ndarray, y: np.ndarray, *, C: float = 10.0, gamma: Any = "scale", where: str = "training set"):
    """The paper's SVM (StandardScaler + RBF SVC, C 10, gamma 'scale'): ``igate.gesture.svm.train_svm``."""
    from igate.gesture.svm import SvmError, train_svm

    try:
        return train_svm(X, y, C=C, gamma=gamma)
    except SvmError as e:
        raise GestureEvalError(f"{where}: {e}") from None


def _confusion(y_true: np.ndarray, y_pred: np.ndarray, labels: Sequence[str]) -> np.ndarray:
    index = {c: i for i, c in enumerate(labels)}
    m = np.zeros((len(labels), len(labels)), dtype=int)
    for t, p in zip(y_true, y_pred):
        m[index[t], index[p]] += 1
    return m


def _score(model, X: np.ndarray, y: np.ndarray) -> tuple[float, np.ndarray]:
    pred = np.asarray(model.predict(X)).astype(str)
    return float(np.mean(pred == y)), pred


# --------------------------------------------------------------------------- protocol 1


def within_session(
    X: np.ndarray,
    y: np.ndarray,
    *,
    test_fraction: float = 0.25,
    seed: int = 42,
    C: float = 10.0,
    gamma: Any = "scale",
    where: str = "session",
) -> dict[str, Any]:
    """Stratified random split (the paper's 75/25 at seed 42): accuracy and counts."""
    from sklearn.model_selection import train_test_split

    y = np.asarray(y).astype(str)
    classes, counts = np.unique(y, return_counts=True)
    if len(classes) < 2:
        raise GestureEvalError(f"{where}: needs at least 2 classes for a split; has {list(classes)}")
    if counts.min() < 2:
        raise GestureEvalError(
            f"{where}: class {classes[np.argmin(counts)]!r} has {counts.min()} frame(s); a stratified split needs >= 2"
        )
    try:
        X_tr, X_te, y_tr, y_te = train_test_split(X, y, test_size=test_fraction, random_state=seed, stratify=y)
    except ValueError as e:  # too few frames for the requested test share
        raise GestureEvalError(f"{where}: cannot make a stratified {test_fraction:.0%} split: {e}") from None
    model = fit_classifier(X_tr, y_tr, C=C, gamma=gamma, where=where)
    acc, pred = _score(model, X_te, y_te)
    labels = _labels_present(y)
    conf = _confusion(y_te, pred, labels)
    return {"accuracy": acc, "macro_f1": macro_f1(conf), "n_train": int(len(y_tr)), "n_test": int(len(y_te)),
            "labels": labels, "confusion": conf.tolist()}


def sampling_density(
    X: np.ndarray,
    y: np.ndarray,
    *,
    per_class: Sequence[int] = DENSITY_PER_CLASS,
    seed: int = 42,
    test_fraction: float = 0.25,
    C: float = 10.0,
    gamma: Any = "scale",
    where: str = "session",
) -> list[dict[str, Any]]:
    """Within-session accuracy after retaining ``n`` frames per class (random, seeded).

    Fewer retained frames of the same recording means fewer near-duplicates across the
    split, so a rising curve is the leakage signature (paper, A: 0.949 / 0.984 / 0.997).
    A class with fewer than ``n`` frames keeps all of them (``n_retained`` reports it).
    """
    y = np.asarray(y).astype(str)
    rng = np.random.default_rng(seed)
    out = []
    for n in per_class:
        if int(n) < 2:
            raise GestureEvalError(f"{where}: per_class must be >= 2; got {n}")
        keep = []
        for c in np.unique(y):
            idx = np.flatnonzero(y == c)
            keep.append(idx if idx.size <= n else np.sort(rng.choice(idx, size=int(n), replace=False)))
        k = np.concatenate(keep)
        res = within_session(X[k], y[k], test_fraction=test_fraction, seed=seed, C=C, gamma=gamma, where=where)
        counts = np.unique(y[k], return_counts=True)[1]
        out.append({"per_class": int(n), "n_retained_min": int(counts.min()), **res})
    return out


# --------------------------------------------------------------------------- protocol 2


def leave_one_session_out(
    Xs: Sequence[np.ndarray],
    ys: Sequence[np.ndarray],
    names: Sequence[str],
    *,
    C: float = 10.0,
    gamma: Any = "scale",
    labels: Sequence[str] | None = None,
) -> dict[str, Any]:
    """Grouped K-fold with one fold per session: train on the rest, test on the held-out one.

    ``mean`` is the unweighted mean of the per-session accuracies (the paper's 0.910);
    ``pooled`` weights by frames.  ``confusion`` sums the folds (rows true, columns
    predicted, in ``labels`` order).
    """
    if len(Xs) < 2:
        raise GestureEvalError(f"leave-one-session-out needs >= 2 sessions; got {len(Xs)}")
    labels = list(labels) if labels is not None else _labels_present(*ys)
    per, n_correct, n_total = {}, 0, 0
    conf = np.zeros((len(labels), len(labels)), dtype=int)
    for k, name in enumerate(names):
        X_tr = np.concatenate([X for j, X in enumerate(Xs) if j != k])
        y_tr = np.concatenate([np.asarray(y).astype(str) for j, y in enumerate(ys) if j != k])
        model = fit_classifier(X_tr, y_tr, C=C, gamma=gamma, where=f"sessions other than {name!r}")
        y_te = np.asarray(ys[k]).astype(str)
        acc, pred = _score(model, Xs[k], y_te)
        per[name] = acc
        n_correct += int(np.sum(pred == y_te))
        n_total += len(y_te)
        conf += _confusion(y_te, pred, labels)
    return {
        "per_session": per,
        "mean": float(np.mean(list(per.values()))),
        "pooled": n_correct / n_total,
        "macro_f1": macro_f1(conf),
        "labels": list(labels),
        "confusion": conf.tolist(),
    }


def transfer_matrix(
    Xs: Sequence[np.ndarray],
    ys: Sequence[np.ndarray],
    *,
    C: float = 10.0,
    gamma: Any = "scale",
) -> np.ndarray:
    """M[i, j] = accuracy of a model trained on session i alone, tested on session j.

    The diagonal is NaN: a session tested on itself is protocol 1, not transfer.
    """
    k = len(Xs)
    if k < 2:
        raise GestureEvalError(f"a transfer matrix needs >= 2 sessions; got {k}")
    m = np.full((k, k), np.nan)
    for i in range(k):
        model = fit_classifier(Xs[i], np.asarray(ys[i]).astype(str), C=C, gamma=gamma, where=f"session #{i}")
        for j in range(k):
            if i != j:
                m[i, j] = _score(model, Xs[j], np.asarray(ys[j]).astype(str))[0]
    return m


_MISSING = {"", "unknown", "none", "n/a", "?"}


def _factor_value(meta: Mapping[str, Any], key: str) -> str | None:
    """The normalised metadata value, or None when absent or recorded as unknown (imports)."""
    v = str(meta.get(key) or "").strip().lower()
    return None if v in _MISSING else v


def factor_changed(meta_train: Mapping[str, Any], meta_test: Mapping[str, Any]) -> str:
    """Which capture factor differs between two sessions: neither/background/illumination/both.

    A session whose background or illumination is missing or "unknown" gives "unknown"
    (the pair is left out of the grouping).  Values compare case- and space-insensitively.
    """
    vals = [_factor_value(m, k) for m in (meta_train, meta_test) for k in ("background", "illumination")]
    if any(v is None for v in vals):
        return "unknown"
    bg, il = vals[0] != vals[2], vals[1] != vals[3]
    return {(False, False): "neither", (True, False): "background", (False, True): "illumination"}.get(
        (bg, il), "both"
    )


def hand_scale_overlap(palm_test: np.ndarray, palm_train: np.ndarray) -> float:
    """Share of the test session's palm lengths inside the training session's 5th-95th pct."""
    return stats.overlap_fraction(palm_test, palm_train, lo_pct=5.0, hi_pct=95.0)


def factor_analysis(pairs: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """Group ordered pairs by the factor that changes; exact test background vs illumination.

    ``pairs``: dicts with ``accuracy``, ``factor``, and optionally ``hand_scale_overlap``,
    ``shared_background``, ``shared_illumination``.  Returns per-group n/mean/min/max,
    the two-sided exact permutation p between the two single-factor groups with the
    smallest p the group sizes allow, and Pearson r of transfer against the hand-scale
    overlap and against the shared-factor indicators (NaN -> None when undefined).
    """
    groups: dict[str, Any] = {}
    for f in FACTORS:
        acc = [p["accuracy"] for p in pairs if p["factor"] == f]
        groups[f] = (
            {"n": len(acc), "mean": float(np.mean(acc)), "min": float(np.min(acc)), "max": float(np.max(acc))}
            if acc
            else {"n": 0, "mean": None, "min": None, "max": None}
        )
    bg = [p["accuracy"] for p in pairs if p["factor"] == "background"]
    il = [p["accuracy"] for p in pairs if p["factor"] == "illumination"]
    test: dict[str, Any] = {"group_a": "background", "group_b": "illumination", "p": None, "min_attainable_p": None}
    if bg and il:
        test["p"] = stats.exact_permutation_test(bg, il)
        test["min_attainable_p"] = stats.min_attainable_p(len(bg), len(il))
    acc_all = [p["accuracy"] for p in pairs]
    corr: dict[str, Any] = {}
    for key in ("hand_scale_overlap", "shared_background", "shared_illumination"):
        vals = [p.get(key) for p in pairs]
        ok = [i for i, v in enumerate(vals) if v is not None]
        corr[key] = (
            _nan_to_none(stats.pearson_r([float(vals[i]) for i in ok], [acc_all[i] for i in ok]))
            if len(ok) >= 2
            else None
        )
    return {"groups": groups, "test": test, "pearson_r_with_transfer": corr}


def _nan_to_none(x: float | None) -> float | None:
    return None if x is None or (isinstance(x, float) and math.isnan(x)) else float(x)


def evaluate_sessions(
    sessions: Sequence[EvalSession],
    *,
    variants: Sequence[str] = COMPARE_VARIANTS,
    seed: int = 42,
    test_fraction: float = 0.25,
    density_per_class: Sequence[int] = DENSITY_PER_CLASS,
    mirror_left: bool = False,
    C: float = 10.0,
    gamma: Any = "scale",
) -> dict[str, Any]:
    """Protocols 1 and 2 over ``sessions`` for each feature variant (JSON-ready dict)."""
    if not sessions:
        raise GestureEvalError("no sessions given")
    names = [s.name for s in sessions]
    if len(set(names)) != len(names):
        raise GestureEvalError(f"session names must be unique; got {names}")
    # x/y-only imports (kinivi) are divided by each row's max |value|: hand size is
    # normalised away, so there is no hand-scale distribution to compare.
    palms = [None if s.is_2d else s.palm_lengths() for s in sessions]
    result: dict[str, Any] = {
        "schema": SCHEMA,
        "seed": int(seed),
        "variants": list(variants),
        "sessions": [
            {
                "name": s.name,
                "n": s.n,
                "per_class": {c: int(np.sum(s.labels == c)) for c in TRAIN_LABELS if c in GESTURES or np.any(s.labels == c)},
                "background": s.meta.get("background"),
                "illumination": s.meta.get("illumination"),
                "palm_length_p5_p50_p95": None if p is None else [float(v) for v in np.percentile(p, [5, 50, 95])],
            }
            for s, p in zip(sessions, palms)
        ],
        "by_variant": {},
    }
    pair_base = []
    for i, j in itertools.permutations(range(len(sessions)), 2):
        mi, mj = sessions[i].meta, sessions[j].meta
        pair_base.append(
            {
                "train": names[i],
                "test": names[j],
                "factor": factor_changed(mi, mj),
                "hand_scale_overlap": None if palms[i] is None or palms[j] is None else hand_scale_overlap(palms[j], palms[i]),
                "shared_background": _shared(mi, mj, "background"),
                "shared_illumination": _shared(mi, mj, "illumination"),
                "_ij": (i, j),
            }
        )
    for variant in variants:
        Xs = [s.features(variant, mirror_left=mirror_left) for s in sessions]
        ys = [s.labels for s in sessions]
        kw = dict(C=C, gamma=gamma)
        out: dict[str, Any] = {
            "within_session": {
                s.name: within_session(X, s.labels, test_fraction=test_fraction, seed=seed, where=f"session {s.name!r}", **kw)
                for s, X in zip(sessions, Xs)
            },
            "sampling_density": {
                s.name: sampling_density(
                    X, s.labels, per_class=density_per_class, seed=seed, test_fraction=test_fraction,
                    where=f"session {s.name!r}", **kw,
                )
                for s, X in zip(sessions, Xs)
            },
        }
        if len(sessions) >= 2:
            out["loso"] = leave_one_session_out(Xs, ys, names, **kw)
            m = transfer_matrix(Xs, ys, **kw)
            pairs = []
            for b in pair_base:
                i, j = b["_ij"]
                pairs.append({k: v for k, v in b.items() if k != "_ij"} | {"accuracy": float(m[i, j])})
            out["transfer"] = {
                "sessions": names,
                "matrix": [[_nan_to_none(v) for v in row] for row in m],
                "mean_off_diagonal": float(np.nanmean(m)),
                "pairs": pairs,
            }
            out["factors"] = factor_analysis(pairs)
        out["within_session_mean"] = float(np.mean([v["accuracy"] for v in out["within_session"].values()]))
        result["by_variant"][variant] = out
    result["summary"] = {
        v: {
            "within_session_mean": r["within_session_mean"],
            "within_session_macro_f1_mean": float(np.mean([v["macro_f1"] for v in r["within_session"].values()])),
            "loso_mean": r.get("loso", {}).get("mean"),
            "loso_macro_f1": r.get("loso", {}).get("macro_f1"),
            "transfer_mean": r.get("transfer", {}).get("mean_off_diagonal"),
            "r_overlap_transfer": r.get("factors", {}).get("pearson_r_with_transfer", {}).get("hand_scale_overlap"),
        }
        for v, r in result["by_variant"].items()
    }
    return result


def _shared(ma: Mapping[str, Any], mb: Mapping[str, Any], key: str) -> float | None:
    a, b = _factor_value(ma, key), _factor_value(mb, key)
    if a is None or b is None:
        return None
    return 1.0 if a == b else 0.0


# --------------------------------------------------------------------------- protocol 3


@dataclass(frozen=True)
class Hold:
    """One cued hold: the cue is shown at ``cue_s``; frames in [record_start_s, record_end_s) count."""

    hold_id: int
    round_index: int
    cue: str
    cue_s: float
    record_start_s: float
    record_end_s: float


def cued_hold_schedule(
    seed: int,
    rounds: int = 6,
    *,
    classes: Sequence[str] = GESTURES,
    form_s: float = 5.0,
    record_s: float = 6.0,
    start_s: float = 0.0,
) -> list[Hold]:
    """The paper's cued protocol: ``rounds`` rounds, each every class once in random order.

    Per hold: cue, ``form_s`` (5 s) to form the gesture, then ``record_s`` (6 s)
    recorded; the next cue follows the end of recording.  6 x 7 = 42 holds, 462 s.
    """
    if rounds < 1:
        raise GestureEvalError(f"rounds must be >= 1; got {rounds}")
    if form_s < 0 or record_s <= 0:
        raise GestureEvalError(f"need form_s >= 0 and record_s > 0; got {form_s}, {record_s}")
    if not classes:
        raise GestureEvalError("classes must not be empty")
    rng = np.random.default_rng(seed)
    holds, t = [], float(start_s)
    for r in range(rounds):
        for c in rng.permutation(len(classes)):
            holds.append(Hold(len(holds), r, str(classes[c]), t, t + form_s, t + form_s + record_s))
            t += form_s + record_s
    return holds


@dataclass(frozen=True)
class HoldRecords:
    """Per-frame records of a cued capture: hold id, cue, prediction, hand detected.

    Frames without a detected hand are scored as :data:`NONE` whatever ``prediction``
    holds, so a missed detection always counts against unconditioned recall.
    """

    hold_id: np.ndarray
    cue: np.ndarray
    prediction: np.ndarray
    hand_detected: np.ndarray
    #: optional (n, 21, 3) landmarks (NaN where no hand) for the vocabulary-packing diagnostic
    landmarks: np.ndarray | None = None

    def __post_init__(self) -> None:
        n = len(self.hold_id)
        if self.landmarks is not None:
            lms = np.asarray(self.landmarks, dtype=np.float64)
            if lms.shape != (n, 21, 3):
                raise GestureEvalError(f"hold records: landmarks must be ({n}, 21, 3); got {lms.shape}")
            object.__setattr__(self, "landmarks", lms)
        for name in ("cue", "prediction", "hand_detected"):
            if len(getattr(self, name)) != n:
                raise GestureEvalError(f"hold records: {name} has {len(getattr(self, name))} rows, hold_id has {n}")
        if n == 0:
            raise GestureEvalError("hold records are empty")
        det = np.asarray(self.hand_detected, dtype=bool)
        pred = np.where(det, np.asarray(self.prediction).astype(str), NONE)
        cue = np.asarray(self.cue).astype(str)
        bad = sorted(set(cue.tolist()) - set(TRAIN_LABELS))
        if bad:
            raise GestureEvalError(f"hold records: unknown cue label(s) {bad}; expected {', '.join(TRAIN_LABELS)}")
        badp = sorted(set(pred.tolist()) - set(TRAIN_LABELS) - {NONE})
        if badp:
            raise GestureEvalError(f"hold records: unknown prediction(s) {badp}; expected a gesture, {OTHER!r} or {NONE!r}")
        hid = np.asarray(self.hold_id)
        for h in np.unique(hid):
            if len(set(cue[hid == h].tolist())) != 1:
                raise GestureEvalError(f"hold records: hold {str(h)!r} has more than one cue")
        object.__setattr__(self, "hold_id", hid)
        object.__setattr__(self, "cue", cue)
        object.__setattr__(self, "prediction", pred)
        object.__setattr__(self, "hand_detected", det)


_TRUE = {"1", "true", "yes", "y", "t"}
_FALSE = {"0", "false", "no", "n", "f", ""}


def load_hold_records(path: str | Path) -> HoldRecords:
    """Read a per-frame CSV: header with ``hold_id, cue, prediction, hand_detected``.

    ``prediction`` may be empty (or ``none``) on frames without a hand.  Optional columns
    ``x0, y0, z0, ..., x20, y20, z20`` (z may be omitted; empty cells on no-hand frames)
    carry the landmarks for the digit-extension diagnostic.  Other columns are ignored.
    """
    p = Path(path)
    try:
        with p.open(newline="", encoding="utf-8") as fh:
            reader = csv.DictReader(fh)
            need = ("hold_id", "cue", "prediction", "hand_detected")
            missing = [c for c in need if c not in (reader.fieldnames or [])]
            if missing:
                raise GestureEvalError(f"{p}: missing column(s) {missing}; expected a header with {', '.join(need)}")
            rows = list(reader)
    except OSError as e:
        raise GestureEvalError(f"cannot read hold records {str(p)!r}: {e.strerror}") from None
    except (UnicodeDecodeError, csv.Error) as e:
        raise GestureEvalError(f"hold records {str(p)!r}: not a UTF-8 CSV ({e}); expected a header with "
                               "hold_id, cue, prediction, hand_detected") from None
    det = []
    for k, r in enumerate(rows, start=2):
        v = (r["hand_detected"] or "").strip().lower()
        if v not in _TRUE | _FALSE:
            raise GestureEvalError(f"{p}, line {k}: hand_detected must be 0/1 or true/false; got {r['hand_detected']!r}")
        det.append(v in _TRUE)
    fields = reader.fieldnames or []
    lms = None
    if all(f"{a}{i}" in fields for a in "xy" for i in range(21)):
        lms = np.full((len(rows), 21, 3), np.nan)
        axes = "xyz" if all(f"z{i}" in fields for i in range(21)) else "xy"
        for k, r in enumerate(rows):
            if det[k]:
                try:
                    lms[k, :, : len(axes)] = [[float(r[f"{a}{i}"]) for a in axes] for i in range(21)]
                except (TypeError, ValueError):
                    raise GestureEvalError(f"{p}, line {k + 2}: landmark columns must be numbers on frames with a hand") from None
    return HoldRecords(
        landmarks=lms,
        hold_id=np.array([r["hold_id"] for r in rows]),
        cue=np.array([r["cue"].strip() for r in rows]),
        prediction=np.array([(r["prediction"] or NONE).strip() for r in rows]),
        hand_detected=np.array(det, dtype=bool),
    )


def _hold_vote(cue: str, preds: np.ndarray) -> tuple[str, bool]:
    """Majority vote of one hold.  Conservative on ties: correct only if the cue wins outright."""
    labels, counts = np.unique(preds, return_counts=True)
    top = counts.max()
    winners = [str(l) for l, c in zip(labels, counts) if c == top]
    correct = winners == [cue]
    # Report a non-cue winner on a tie so the vote label agrees with "correct".
    order = list(TRAIN_LABELS) + [NONE]
    others = sorted((w for w in winners if w != cue), key=order.index)
    return (cue if correct else others[0]), correct


def score_cued_holds(
    records: HoldRecords,
    *,
    classes: Sequence[str] = GESTURES,
    confidence: float = 0.95,
    n_boot: int = 2000,
    seed: int = 0,
) -> dict[str, Any]:
    """Score a cued capture per frame and per hold (the paper's Table III).

    Per frame: accuracy over all cued frames (no-hand frames are wrong), its Wilson
    interval (frames treated as independent -- optimistic) and a hold-clustered
    bootstrap (holds resampled).  Per hold: majority vote over the hold's frames (no-hand
    frames vote "none"; a tie is not a win for the cue), Wilson interval over holds (the independent unit: one cue, one formed gesture).  Per class:
    recall (unconditioned) and recall given detection, precision, F1, detection rate.
    The confusion matrix has rows = cue (``classes``), columns = ``classes`` + OTHER + none:
    OTHER ("not a gesture", issue 17) is counted as its own answer, never as a command.
    ``OTHER`` cues (a relaxed hand, cued) are scored like any class when present, and
    ``false_command_rate`` = the share of OTHER-cued hand frames read as a motion command.
    """
    cue, pred, det, hid = records.cue, records.prediction, records.hand_detected, records.hold_id
    if OTHER in set(cue.tolist()) and OTHER not in classes:
        classes = list(classes) + [OTHER]
    correct = (pred == cue).astype(float)
    n = int(correct.size)
    k = int(correct.sum())
    frame_lo, frame_hi = stats.wilson_interval(k, n, confidence=confidence)
    boot_lo, boot_hi = stats.cluster_bootstrap_ci(correct, hid, n_boot=n_boot, seed=seed, confidence=confidence)
    holds = []
    for h in dict.fromkeys(hid.tolist()):  # first-appearance order
        m = hid == h
        vote, ok = _hold_vote(str(cue[m][0]), pred[m])
        holds.append(
            {"hold_id": str(h), "cue": str(cue[m][0]), "vote": vote, "correct": ok, "n_frames": int(m.sum()),
             "frame_accuracy": float(correct[m].mean()), "detection_rate": float(det[m].mean())}
        )
    n_h = len(holds)
    k_h = sum(h["correct"] for h in holds)
    hold_lo, hold_hi = stats.wilson_interval(k_h, n_h, confidence=confidence)
    per_class = {}
    for c in classes:
        cued = cue == c
        said = pred == c
        tp = int(np.sum(cued & said))
        n_c, n_det, n_said = int(cued.sum()), int(np.sum(cued & det)), int(said.sum())
        recall = tp / n_c if n_c else None
        # Never predicted: precision 0 (scikit-learn's zero_division=0, the paper's 0.000).
        prec = tp / n_said if n_said else (0.0 if n_c else None)
        f1 = None
        if recall is not None and prec is not None:
            f1 = 2 * prec * recall / (prec + recall) if prec + recall > 0 else 0.0
        c_holds = [h for h in holds if h["cue"] == c]
        per_class[c] = {
            "n_frames": n_c,
            "recall": recall,
            "recall_given_detection": tp / n_det if n_det else None,
            "precision": prec,
            "f1": f1,
            "detection_rate": n_det / n_c if n_c else None,
            "n_holds": len(c_holds),
            "holds_correct": sum(h["correct"] for h in c_holds),
            "holds_wilson": list(stats.wilson_interval(sum(h["correct"] for h in c_holds), len(c_holds),
                                                       confidence=confidence)) if c_holds else None,
        }
    said = set(pred.tolist())
    cols = (list(classes) + [c for c in GESTURES if c not in classes and c in said]
            + [c for c in (OTHER, NONE) if c not in classes])
    other_hand = (cue == OTHER) & det
    motion = np.isin(pred, [g for g in GESTURES if g != "CENTER"])
    macro = [v["f1"] for v in per_class.values() if v["f1"] is not None and v["n_frames"]]
    return {
        "macro_f1": float(np.mean(macro)) if macro else None,
        "false_command_rate": float(np.mean(motion[other_hand])) if other_hand.any() else None,
        "n_other_hand_frames": int(other_hand.sum()),
        "per_frame": {"accuracy": k / n, "n": n, "correct": k, "wilson": [frame_lo, frame_hi],
                      "hold_bootstrap": [boot_lo, boot_hi], "n_boot": int(n_boot), "seed": int(seed)},
        "per_hold": {"accuracy": k_h / n_h, "n": n_h, "correct": int(k_h), "wilson": [hold_lo, hold_hi]},
        "detection_rate": float(det.mean()),
        "confidence": confidence,
        "per_class": per_class,
        "confusion": {"rows": list(classes), "cols": cols,
                      "matrix": _confusion_rect(cue, pred, list(classes), cols).tolist()},
        "holds": holds,
    }


def _confusion_rect(true: np.ndarray, pred: np.ndarray, rows: list[str], cols: list[str]) -> np.ndarray:
    ri, ci = {c: i for i, c in enumerate(rows)}, {c: i for i, c in enumerate(cols)}
    m = np.zeros((len(rows), len(cols)), dtype=int)
    for t, p in zip(true, pred):
        if t in ri:
            m[ri[t], ci[p]] += 1
    return m


# --------------------------------------------------------------------------- diagnostics

# (tip, MCP) per digit; the thumb's "MCP" is MediaPipe point 2 (THUMB_MCP).
DIGITS: dict[str, tuple[int, int]] = {
    "thumb": (4, 2),
    "index": (8, 5),
    "middle": (12, 9),
    "ring": (16, 13),
    "little": (20, 17),
}


def digit_extension(landmarks: np.ndarray, *, image_wh_px: tuple[int, int] | None = None) -> np.ndarray:
    """Per-digit extension / palm length, shape (n, 5) in :data:`DIGITS` order.

    Extension = 2-D distance fingertip -> that digit's MCP; palm length = wrist ->
    middle MCP (:func:`igate.gesture.features.palm_length`'s definition).  Both in pixels
    when ``image_wh_px`` is given (normalised x and y are different units on a 4:3
    frame), else in normalised units.  A curled digit reads low, an extended one high.
    """
    lms = np.asarray(landmarks, dtype=np.float64)
    if lms.ndim == 2:
        lms = lms[None]
    if lms.ndim != 3 or lms.shape[1] != 21 or lms.shape[2] < 2:
        raise GestureEvalError(f"landmarks must be (n, 21, 2|3); got {np.asarray(landmarks).shape}")
    xy = lms[:, :, :2] * (np.array(image_wh_px, dtype=float) if image_wh_px else 1.0)
    palm = np.linalg.norm(xy[:, feat.MIDDLE_MCP] - xy[:, feat.WRIST], axis=1)
    if np.any(palm <= 0):
        raise GestureEvalError("landmarks: a frame has zero palm length (wrist == middle MCP)")
    ext = np.stack([np.linalg.norm(xy[:, t] - xy[:, m], axis=1) for t, m in DIGITS.values()], axis=1)
    return ext / palm[:, None]


def extension_by_cue_prediction(
    landmarks: np.ndarray,
    cues: Sequence[str],
    predictions: Sequence[str],
    *,
    image_wh_px: tuple[int, int] | None = None,
) -> list[dict[str, Any]]:
    """Mean per-digit extension / palm length for every (cue, prediction) cell with frames.

    The paper's vocabulary-packing check: over frames cued BACK, the little finger reads
    0.884 on frames predicted LEFT against 0.551 on those read correctly.
    """
    ext = digit_extension(landmarks, image_wh_px=image_wh_px)
    cues_a, preds_a = np.asarray(cues).astype(str), np.asarray(predictions).astype(str)
    if not (len(cues_a) == len(preds_a) == ext.shape[0]):
        raise GestureEvalError(
            f"need one cue and prediction per frame; got {len(cues_a)} cues, {len(preds_a)} predictions, {ext.shape[0]} frames"
        )
    out = []
    for c, p in sorted(set(zip(cues_a.tolist(), preds_a.tolist()))):
        m = (cues_a == c) & (preds_a == p)
        out.append({"cue": c, "prediction": p, "n": int(m.sum()),
                    "extension": {d: float(v) for d, v in zip(DIGITS, ext[m].mean(axis=0))}})
    return out


def accuracy_gap_shares(
    cue_a: Sequence[str],
    pred_a: Sequence[str],
    cue_b: Sequence[str],
    pred_b: Sequence[str],
    *,
    classes: Sequence[str] = GESTURES,
) -> dict[str, Any]:
    """Decompose the per-frame accuracy gap acc_a - acc_b into per-class contributions.

    acc = sum_c (n_c / N) * recall_c, so class c contributes
    (n_a,c / N_a) recall_a,c - (n_b,c / N_b) recall_b,c and the contributions sum to
    the gap exactly even when the two captures have different frame counts.  ``share``
    is contribution / gap (None when the gap is 0).  The paper: of the SVM-rule gap of
    0.199, FORWARD and BACK give 0.162 (82%).
    """
    ca, pa = np.asarray(cue_a).astype(str), np.asarray(pred_a).astype(str)
    cb, pb = np.asarray(cue_b).astype(str), np.asarray(pred_b).astype(str)
    if ca.size == 0 or cb.size == 0 or ca.size != pa.size or cb.size != pb.size:
        raise GestureEvalError("accuracy_gap_shares: need non-empty, equal-length cue and prediction arrays per classifier")
    acc_a, acc_b = float(np.mean(ca == pa)), float(np.mean(cb == pb))
    gap = acc_a - acc_b
    per = {}
    for c in classes:
        contrib = float(np.sum((ca == c) & (pa == c)) / ca.size - np.sum((cb == c) & (pb == c)) / cb.size)
        per[c] = {"contribution": contrib, "share": contrib / gap if gap != 0 else None}
    outside = gap - sum(v["contribution"] for v in per.values())  # cues outside `classes`
    return {"accuracy_a": acc_a, "accuracy_b": acc_b, "gap": gap, "per_class": per, "unattributed": outside}


# --------------------------------------------------------------------------- entry point


def _load_sessions(paths: Sequence[str | Path]) -> list[EvalSession]:
    """Load session files; names are their ``session_id`` (else the file stem), made unique."""
    from igate.gesture.dataset import DatasetError, load_session

    out = []
    for p in paths:
        path = Path(p)
        try:
            s = load_session(path)
        except DatasetError as e:  # already names the file and the problem
            raise GestureEvalError(str(e)) from None
        sid = s.meta.get("session_id")
        out.append(EvalSession.from_dataset(s, name=str(sid) if sid else path.stem))
    names = [s.name for s in out]
    if len(set(names)) != len(names):  # duplicate ids: fall back to the file paths
        out = [EvalSession(str(p), s.landmarks, s.labels, s.handedness, s.meta, s.image_wh_px) for p, s in zip(paths, out)]
        if len({s.name for s in out}) != len(out):
            raise GestureEvalError(f"the same session file is given twice: {[str(p) for p in paths]}")
    return out


def resolve_variants(variant: str | Sequence[str], sessions: Sequence[EvalSession]) -> tuple[str, ...]:
    """``"compare"`` -> image and scale-invariant (or kinivi2d alone for x/y-only data)."""
    if isinstance(variant, str):
        if variant == "compare":
            return ("kinivi2d",) if any(s.is_2d for s in sessions) else COMPARE_VARIANTS
        variant = (variant,)
    bad = [v for v in variant if v not in feat.FEATURE_VARIANTS]
    if bad:
        raise GestureEvalError(f"unknown feature variant(s) {bad}; expected 'compare' or one of {', '.join(feat.FEATURE_VARIANTS)}")
    return tuple(variant)


def _row_keys(session: Any) -> set[bytes]:
    xy = np.round(np.asarray(session.landmarks, dtype=np.float64)[:, :, :2], 4)
    return {r.tobytes() for r in xy}


def _check_disjoint(train: Sequence[Any], evaluation: Sequence[Any]) -> None:
    """A landmark row (x, y to 1e-4) in both an auxiliary training and an evaluation session is an error."""
    ev = {}
    for s in evaluation:
        for k in _row_keys(s):
            ev[k] = s.name
    for s in train:
        both = _row_keys(s) & ev.keys()
        if both:
            raise GestureEvalError(f"--other-train session {s.name!r} shares {len(both)} landmark rows with --nonvocab "
                                   f"session {ev[next(iter(both))]!r}: the false-command rate needs hands never trained on")


def run_gesture_eval(
    session_paths: Sequence[str | Path],
    *,
    out_dir: str | Path,
    variant: str | Sequence[str] = "compare",
    seed: int = 42,
    hold_records: Sequence[str | Path] = (),
    mirror_left: bool | None = None,
    plots: bool = True,
    gesture_cfg: Any = None,
    blocks: int | None = None,
    nonvocab: Sequence[str | Path] = (),
    other_train: Sequence[str | Path] = (),
) -> dict[str, Any]:
    """``igate eval gesture SESSION... --out DIR [--variant V] [--holds CSV...]``.

    Loads the sessions (``igate.gesture.dataset``), runs protocols 1-2 for each variant
    (``compare`` = image vs scale-invariant), scores any cued-hold record CSVs (protocol
    3; with two files also the per-class gap decomposition, first minus second), and
    writes ``gesture_eval.json``, ``gesture_eval.md`` and PNG plots into ``out_dir``.
    ``gesture_cfg`` (a :class:`igate.config.GestureConfig`) supplies the SVM's C and
    gamma, the held-out fraction and ``mirror_left``; without it the paper's defaults
    (C 10, gamma "scale", 25%, no mirroring).  Returns the JSON-ready result.

    Issue 17: ``blocks`` K cuts a single session file into K contiguous per-class blocks
    (``split_contiguous``) that stand in for sessions in protocol 2 (a blocked
    leave-one-session-out); every protocol reports macro-F1 and its confusion.
    ``nonvocab`` session files (hands that are not gestures, e.g.
    ``tests/gesture/data/nonvocab_hands.npz``) add the ``intent`` section: each
    classifier's vocabulary acceptance beside its false-command rate
    (``igate.analysis.intent_eval``).  ``other_train`` session files (auxiliary training
    rows: public non-vocabulary hands as OTHER, e.g. ``tests/gesture/data/other_train_*.npz``)
    join every SVM fold's training; a landmark row that is also in a ``nonvocab`` file is
    an error (the false-command rate must be measured on hands the SVM never saw).
    """
    from igate.analysis import gesture_eval_report as report

    if not session_paths and not hold_records:
        raise GestureEvalError("nothing to evaluate: give session files and/or --holds record files"
                               + (" (--blocks, --nonvocab and --other-train need session files)"
                                  if blocks or nonvocab or other_train else ""))
    result: dict[str, Any] = {"schema": SCHEMA, "seed": int(seed)}
    if blocks is not None and len(session_paths) != 1:
        raise GestureEvalError(f"--blocks splits ONE session file into contiguous blocks; got {len(session_paths)} files")
    if session_paths:
        sessions = _load_sessions(session_paths)
        if blocks is not None:
            from igate.gesture.dataset import DatasetError, load_session, split_contiguous

            try:
                parts = split_contiguous(load_session(Path(session_paths[0])), int(blocks))
            except DatasetError as e:
                raise GestureEvalError(f"--blocks {blocks}: {e}") from None
            sessions = [EvalSession.from_dataset(b) for b in parts]
        kw: dict[str, Any] = {}
        if gesture_cfg is not None:
            kw = dict(C=float(gesture_cfg.svm_C), gamma=gesture_cfg.svm_gamma, test_fraction=float(gesture_cfg.test_fraction),
                      mirror_left=bool(gesture_cfg.mirror_left))
        if mirror_left is not None:
            kw["mirror_left"] = bool(mirror_left)
        result = evaluate_sessions(sessions, variants=resolve_variants(variant, sessions), seed=seed, **kw)
        if blocks is not None:
            result["blocks"] = {"k": int(blocks), "parent": str(session_paths[0]),
                                "note": "protocol 2's 'sessions' are contiguous per-class blocks of one file"}
    if other_train and not nonvocab:
        raise GestureEvalError("--other-train adds OTHER rows to the SVM's training for the false-command rate: "
                               "give --nonvocab too")
    if nonvocab:
        import tempfile

        from igate.analysis.intent_eval import evaluate_intent
        from igate.config import GestureConfig
        from igate.gesture.dataset import DatasetError, load_session

        try:
            vocab_s = [load_session(Path(p)) for p in session_paths]
            nonvocab_s = [load_session(Path(p)) for p in nonvocab]
            other_s = [load_session(Path(p)) for p in other_train]
        except DatasetError as e:
            raise GestureEvalError(str(e)) from None
        _check_disjoint(other_s, nonvocab_s)
        with tempfile.TemporaryDirectory() as work:
            result["intent"] = evaluate_intent(vocab_s, nonvocab_s, gesture_cfg=gesture_cfg or GestureConfig(),
                                               blocks=int(blocks or 4), work_dir=work, other_train_sessions=other_s)
    if hold_records:
        scored = {}
        recs = []
        for p in hold_records:
            r = load_hold_records(p)
            recs.append(r)
            sc = score_cued_holds(r, seed=seed)
            if r.landmarks is not None and r.hand_detected.any():
                m = r.hand_detected
                sc["extension_by_cue_prediction"] = extension_by_cue_prediction(
                    r.landmarks[m], r.cue[m], r.prediction[m]
                )
            scored[Path(p).stem] = sc
        result["cued_holds"] = scored
        if len(recs) == 2:
            a, b = recs
            result["cued_hold_gap"] = {"a": Path(hold_records[0]).stem, "b": Path(hold_records[1]).stem} | accuracy_gap_shares(
                a.cue, a.prediction, b.cue, b.prediction
            )
    report.write_all(result, out_dir, plots=plots)
    return result
