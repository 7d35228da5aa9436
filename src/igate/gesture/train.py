"""Train the SVM from sessions and save its artifact (``igate train`` calls this).

Protocol (paper §III-B): features of the chosen variant, stratified 75/25 split at seed
42, ``StandardScaler + SVC(rbf, C=10, gamma="scale")`` fitted on the 75%, accuracy on
the 25%.  The saved model is the one fitted on the 75% (the one whose held-out accuracy
is reported).  Before saving, the numpy predictor is checked against scikit-learn on
every training and held-out row; any disagreement aborts (:class:`TrainError`).

Open-set reject (issue 17, :func:`choose_reject_threshold`): the threshold on ``k_max``
(see ``igate.gesture.svm``) is chosen on **held-out sessions**, never on rows whose
near-duplicate neighbours were trained on: leave-one-session-out over the sessions
given, or, for a single session, over ``reject_blocks`` contiguous per-class blocks
(:meth:`Session.block_ids`); sessions of OTHER rows only are in every fold's training, never
held out.  Each fold is fitted without its held-out part and reads it.  Then, by
``reject_mode``:

* ``"auto"`` (the default; automatic and blind): the strictest of the candidate keep
  quantiles ``REJECT_CANDIDATES`` (0.999 down to 0.90; candidate ``q`` = threshold at the
  ``1 - q`` quantile of held-out vocabulary ``k_max``) under which **every class keeps at
  least ``min_class_acceptance`` (95%, the issue's target) of its held-out rows accepted**
  (read as that class and not rejected).  A class below 95% even with no reject (its rows
  are misread by the classifier, not rejected) is held to what the reject costs it
  instead: it keeps >= 95% of its *correctly read* held-out rows.  If no candidate passes,
  the loosest (0.999) is used and ``met`` is false.  Only held-out vocabulary rows are
  looked at — never non-vocabulary data — so the choice is blind to any false-command
  test.  Session 5 picked 0.97 by hand for notbowen's SVM after seeing its false-command
  rate; this rule replaces that.
* ``"quantile"``: one threshold, the ``1 - keep_quantile`` quantile of ``k_max`` over the
  held-out vocabulary rows (rows labelled OTHER excluded): it keeps ``keep_quantile`` of
  unseen vocabulary rows (session 5's rule; reproduces its numbers).

The choice, every candidate's held-out acceptance per class and the rule are stored in
the artifact's metadata (``reject``) and shown by ``igate train``.

Finger-pattern gate (session 7, :func:`choose_pattern_gate`; ``igate.gesture.svm``): per
motion class, the 4-bit finger patterns (index..little extended or not) that cover at
least ``min_share`` of the class's training rows are stored (``pattern_gate``); at
prediction a motion label whose hand shows another pattern is OTHER.  ``min_share`` is
chosen like the reject, on the same held-out folds (no extra fit): the strictest of
``PATTERN_CANDIDATES`` (0.5 down to 0, 0 = any pattern seen at least once) under which
every motion class keeps >= ``min_class_acceptance`` of its held-out rows accepted with the
reject *and* the gate applied (each fold's patterns from that fold's training rows only); a
class already below it with the reject alone is held to the gate's own cost (>= 95% of the
rows the SVM and the reject accept kept).  Blind as the reject: vocabulary rows only.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from igate.errors import UserError
from igate.gesture.artifact import hash_training_data, save_artifact
from igate.gesture.dataset import DatasetError, Session
from igate.gesture.features import FEATURE_DIMS, FeatureError, features_matrix
from igate.gesture.labels import OTHER, TRAIN_LABELS
from igate.gesture.svm import (DEFAULT_EXTENDED_MAX_DEG, PATTERN_FINGERS, PATTERN_GATED, SvmError,
                               check_extended_max_deg, SvmModel, finger_patterns, pattern_name,
                               parse_gamma, train_svm)


class TrainError(UserError, ValueError):
    """Training data or options that cannot produce a model."""


@dataclass(frozen=True)
class TrainResult:
    path: Path
    sha256: str
    heldout_accuracy: float
    n_train: int
    n_test: int
    feature_variant: str
    class_counts: dict[str, int]
    metadata: dict[str, Any]
    model: SvmModel


def session_features(session: Session, *, feature_variant: str, mirror_left: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """(X, y) of one session under ``feature_variant``."""
    if feature_variant not in FEATURE_DIMS:
        raise TrainError(f"unknown feature variant {feature_variant!r}; expected one of {', '.join(FEATURE_DIMS)}")
    if feature_variant != "kinivi2d" and not session.has_depth:
        raise TrainError(
            f"session {session.name!r} has no z (2-D data, e.g. a kinivi import): only feature variant 'kinivi2d' applies"
        )
    try:
        X = features_matrix(feature_variant, session.landmarks, session.handedness, mirror_left, image_wh_px=session.image_wh_px)
    except FeatureError as e:
        raise TrainError(f"session {session.name!r}: {e}") from None
    return X, session.labels.copy()


def train_from_sessions(
    sessions: Sequence[Session],
    out_path: str | os.PathLike[str],
    *,
    feature_variant: str = "image",
    mirror_left: bool = False,
    C: float = 10.0,
    gamma: str | float = "scale",
    test_fraction: float = 0.25,
    seed: int = 42,
    extra_metadata: Mapping[str, Any] | None = None,
    reject_keep_quantile: float | None = 0.99,
    reject_blocks: int = 4,
    reject_mode: str = "auto",
    reject_min_class_acceptance: float = 0.95,
    pattern_gate: str = "auto",
    pattern_extended_max_deg: float = DEFAULT_EXTENDED_MAX_DEG,
) -> TrainResult:
    from sklearn.model_selection import train_test_split  # noqa: PLC0415

    if pattern_gate not in PATTERN_GATE_MODES:
        raise TrainError(f"pattern gate: expected one of {', '.join(PATTERN_GATE_MODES)}, got {pattern_gate!r}")
    try:
        check_extended_max_deg(pattern_extended_max_deg)
    except SvmError as e:
        raise TrainError(str(e)) from None

    if not sessions:
        raise TrainError("no sessions given: nothing to train on")
    if not 0.0 < test_fraction < 1.0:
        raise TrainError(f"test_fraction: expected 0 < f < 1, got {test_fraction!r}")
    Xs, ys, Ps = [], [], []
    for s in sessions:
        X, y = session_features(s, feature_variant=feature_variant, mirror_left=mirror_left)
        Xs.append(X)
        ys.append(y)
        Ps.append(session_patterns(s, pattern_extended_max_deg))
    X = np.concatenate(Xs)
    y = np.concatenate(ys)
    P = np.concatenate(Ps)
    counts = {g: int(np.sum(y == g)) for g in TRAIN_LABELS if np.any(y == g)}
    too_few = {g: c for g, c in counts.items() if c < 2}
    if len(counts) < 2 or too_few:
        raise TrainError(f"need >= 2 classes with >= 2 samples each for a stratified split; got counts {counts}")
    try:
        # P rides along: the permutation depends on n and stratify only, so X's split is unchanged.
        X_tr, X_te, y_tr, y_te, P_tr, _ = train_test_split(X, y, P, test_size=test_fraction, random_state=seed,
                                                           stratify=y)
    except ValueError as e:
        raise TrainError(f"stratified split failed: {e}") from None
    try:
        pipe = train_svm(X_tr, y_tr, C=C, gamma=parse_gamma(gamma))
    except SvmError as e:
        raise TrainError(str(e)) from None
    model = SvmModel.from_pipeline(pipe)
    for name, Xp in (("training", X_tr), ("held-out", X_te)):
        ours, theirs = model.predict(Xp), pipe.predict(Xp)
        if not np.array_equal(ours, theirs):
            bad = int(np.sum(ours != theirs))
            raise TrainError(f"numpy predictor disagrees with scikit-learn on {bad} {name} rows; not saving")
    acc = float(np.mean(model.predict(X_te) == y_te))
    reject = gate = None
    heldout = None
    if reject_keep_quantile is not None or pattern_gate != "off":
        heldout = heldout_readings(sessions, feature_variant=feature_variant, mirror_left=mirror_left, C=C, gamma=gamma,
                                   blocks=reject_blocks, pattern_extended_max_deg=pattern_extended_max_deg)
    if reject_keep_quantile is not None:
        reject = choose_reject_threshold(sessions, feature_variant=feature_variant, mirror_left=mirror_left, C=C,
                                         gamma=gamma, keep_quantile=reject_keep_quantile, blocks=reject_blocks,
                                         mode=reject_mode, min_class_acceptance=reject_min_class_acceptance,
                                         heldout=heldout)
    if pattern_gate != "off":
        assert heldout is not None
        gate = choose_pattern_gate(heldout, y_tr, P_tr, min_kernel=float((reject or {}).get("min_kernel", 0.0)),
                                   min_class_acceptance=reject_min_class_acceptance,
                                   extended_max_deg=pattern_extended_max_deg)
    meta: dict[str, Any] = {
        "feature_variant": feature_variant,
        "mirror_left": bool(mirror_left),
        "training_data_sha256": hash_training_data(X, y),
        "sessions": [s.name for s in sessions],
        "n_samples": int(X.shape[0]),
        "n_train": int(X_tr.shape[0]),
        "n_test": int(X_te.shape[0]),
        "class_counts": counts,
        "heldout_accuracy": acc,
        "split": {"kind": "stratified", "test_fraction": float(test_fraction), "seed": int(seed)},
        "svm": {"kernel": "rbf", "C": float(C), "gamma": gamma if isinstance(gamma, str) else float(gamma), "gamma_resolved": model.params.gamma},
        "coords": "2-D (x, y) only" if feature_variant == "kinivi2d" else "3-D (x, y, z)",
    }
    if reject is not None:
        meta["reject"] = reject
    if gate is not None:
        meta["pattern_gate"] = gate
    if feature_variant == "kinivi2d":
        meta["image_wh_px"] = list(sessions[0].image_wh_px)
    meta.update(extra_metadata or {})
    digest = save_artifact(out_path, model, metadata=meta)
    return TrainResult(
        path=Path(out_path), sha256=digest, heldout_accuracy=acc, n_train=int(X_tr.shape[0]), n_test=int(X_te.shape[0]),
        feature_variant=feature_variant, class_counts=counts, metadata=meta, model=model,
    )


def _is_auxiliary(session: Session) -> bool:
    return bool(session.meta.get("auxiliary")) or not np.any(np.asarray(session.labels) != OTHER)


@dataclass(frozen=True)
class Heldout:
    """What each calibration fold's model read on its held-out vocabulary rows (one fit per fold)."""

    true: np.ndarray  # (n,) str, held-out vocabulary rows (OTHER rows excluded)
    pred: np.ndarray  # (n,) str, the fold model's label
    k: np.ndarray  # (n,) k_max to the winner's support vectors
    pattern: np.ndarray  # (n,) int, finger pattern of the row
    fold: np.ndarray  # (n,) int, index into train_pattern_counts
    train_pattern_counts: list[dict[str, np.ndarray]]  # per fold: class -> (16,) counts of its training rows' patterns
    how: str


def session_patterns(session: Session, extended_max_deg: float) -> np.ndarray:
    """The finger pattern (``igate.gesture.svm.finger_pattern``) of every row of ``session``."""
    return finger_patterns(session.landmarks, image_wh_px=session.image_wh_px, extended_max_deg=extended_max_deg)


def _pattern_counts(y: np.ndarray, pat: np.ndarray) -> dict[str, np.ndarray]:
    return {str(c): np.bincount(pat[y == c], minlength=1 << len(PATTERN_FINGERS)) for c in np.unique(y)}


def heldout_readings(
    sessions: Sequence[Session], *, feature_variant: str, mirror_left: bool = False, C: float = 10.0,
    gamma: str | float = "scale", blocks: int = 4, pattern_extended_max_deg: float = DEFAULT_EXTENDED_MAX_DEG,
) -> Heldout:
    """Fit one model per calibration fold (module docstring) and read its held-out vocabulary rows."""
    # Auxiliary sessions — OTHER rows only, or marked ``meta["auxiliary"]`` (public photos
    # of non-vocabulary hands, maybe with a few palms as CENTER) — are never held out: they
    # are not a user's session to calibrate on, and a fold without them would be a model
    # that never saw OTHER.  They join every fold's training.
    aux = [_is_auxiliary(s) for s in sessions]
    vocab_sessions = [s for s, a in zip(sessions, aux) if not a]
    other_only = [s for s, a in zip(sessions, aux) if a]
    if not vocab_sessions:
        raise TrainError("reject threshold: every session is auxiliary (OTHER rows only or meta 'auxiliary'): "
                         "no user session to calibrate on")
    if len(vocab_sessions) >= 2:
        folds = list(vocab_sessions)
        how = f"leave-one-session-out over {len(folds)} sessions"
    else:
        from igate.gesture.dataset import split_contiguous  # noqa: PLC0415

        try:
            folds = split_contiguous(vocab_sessions[0], blocks)
        except DatasetError as e:
            raise TrainError(f"reject threshold: {e}") from None
        how = f"leave-one-block-out over {blocks} contiguous per-class blocks of session {vocab_sessions[0].name!r}"
    if other_only:
        how += " (auxiliary sessions " + ", ".join(repr(s.name) for s in other_only) + " in every fold's training)"
    feats = [session_features(f, feature_variant=feature_variant, mirror_left=mirror_left) for f in folds]
    extra = [session_features(s, feature_variant=feature_variant, mirror_left=mirror_left) for s in other_only]
    pats = [session_patterns(f, pattern_extended_max_deg) for f in folds]
    extra_pats = [session_patterns(s, pattern_extended_max_deg) for s in other_only]
    kept: list[np.ndarray] = []
    trues: list[np.ndarray] = []
    preds: list[np.ndarray] = []
    rows_pat: list[np.ndarray] = []
    rows_fold: list[np.ndarray] = []
    counts: list[dict[str, np.ndarray]] = []
    for i, (Xh, yh) in enumerate(feats):
        X_tr = np.concatenate([X for j, (X, _) in enumerate(feats) if j != i] + [X for X, _ in extra])
        y_tr = np.concatenate([y for j, (_, y) in enumerate(feats) if j != i] + [y for _, y in extra])
        if len(np.unique(y_tr)) < 2:
            continue
        try:
            fold_model = SvmModel.from_pipeline(train_svm(X_tr, y_tr, C=C, gamma=parse_gamma(gamma)))
        except SvmError as e:
            raise TrainError(f"reject threshold, fold {folds[i].name!r}: {e}") from None
        vocab = yh != OTHER
        if np.any(vocab):
            lab, k = fold_model.predict_with_kernel(Xh[vocab])
            kept.append(k)
            preds.append(lab)
            trues.append(yh[vocab])
            rows_pat.append(pats[i][vocab])
            rows_fold.append(np.full(int(vocab.sum()), len(counts)))
            p_tr = np.concatenate([p for j, p in enumerate(pats) if j != i] + extra_pats)
            counts.append(_pattern_counts(y_tr, p_tr))
    if not kept:
        raise TrainError("reject threshold: no held-out vocabulary rows (need >= 2 sessions or blocks with >= 2 classes)")
    return Heldout(true=np.concatenate(trues).astype(str), pred=np.concatenate(preds).astype(str), k=np.concatenate(kept),
                   pattern=np.concatenate(rows_pat), fold=np.concatenate(rows_fold), train_pattern_counts=counts, how=how)


PATTERN_GATE_MODES = ("auto", "off")
PATTERN_CANDIDATES = (0.5, 0.3, 0.2, 0.1, 0.05, 0.02, 0.01, 0.0)


def _allowed_patterns(counts: np.ndarray, min_share: float) -> np.ndarray:
    """Patterns seen at least once and on >= ``min_share`` of the class's rows: (16,) bool."""
    n = counts.sum()
    return (counts > 0) & (counts >= min_share * n) if n else np.zeros(counts.shape, dtype=bool)


def choose_pattern_gate(
    heldout: Heldout, y_train: np.ndarray, pattern_train: np.ndarray, *, min_kernel: float = 0.0,
    min_class_acceptance: float = 0.95, extended_max_deg: float = DEFAULT_EXTENDED_MAX_DEG,
) -> dict[str, Any]:
    """The finger-pattern gate (module docstring): ``min_share`` on the held-out folds, the stored
    patterns from the final model's training rows (``y_train``, ``pattern_train``); the artifact's
    ``pattern_gate``."""
    if not 0.0 < min_class_acceptance <= 1.0:
        raise TrainError(f"pattern gate min class acceptance: expected 0 < a <= 1, got {min_class_acceptance!r}")
    h = heldout
    gated = np.isin(h.true, PATTERN_GATED)
    true, pred, pat, fold = h.true[gated], h.pred[gated], h.pattern[gated], h.fold[gated]
    # The SVM and the reject as they stand (what the gate can only take away from).
    ok = (pred == true) & (h.k[gated] >= min_kernel)
    classes = sorted(set(true.tolist()), key=_label_order)
    none16 = np.zeros(1 << len(PATTERN_FINGERS), dtype=np.int64)

    def kept(min_share: float) -> np.ndarray:
        table = [{c: _allowed_patterns(cnt.get(c, none16), min_share) for c in classes} for cnt in h.train_pattern_counts]
        return np.array([table[f][t][p] for f, t, p in zip(fold, true, pat)], dtype=bool)

    base = {c: float(np.mean(ok[true == c])) for c in classes}
    table = []
    for x in PATTERN_CANDIDATES:
        g = kept(x)
        table.append({"min_share": x,
                      "acceptance": {c: float(np.mean((ok & g)[true == c])) for c in classes},
                      "retention": {c: float(np.mean(g[ok & (true == c)])) if np.any(ok & (true == c)) else 1.0
                                    for c in classes}})

    def passes(r: dict[str, Any]) -> bool:
        return all((r["acceptance"][c] if base[c] >= min_class_acceptance else r["retention"][c]) >= min_class_acceptance
                   for c in classes)

    good = [r for r in table if passes(r)]
    pick = max(good, key=lambda r: r["min_share"]) if good else min(table, key=lambda r: r["min_share"])
    y_train = np.asarray(y_train).astype(str)
    final = _pattern_counts(y_train, np.asarray(pattern_train, dtype=np.int64))
    stored, shares = {}, {}
    for c in sorted((c for c in final if c in PATTERN_GATED), key=_label_order):
        cnt = final[c]
        stored[c] = [pattern_name(p) for p in np.flatnonzero(_allowed_patterns(cnt, pick["min_share"]))]
        shares[c] = {pattern_name(p): round(float(cnt[p] / cnt.sum()), 4) for p in np.argsort(-cnt, kind="stable")
                     if cnt[p]}
    return {
        "kind": ("finger pattern (index..little finger extended = total flexion <= extended_max_deg) must be one its "
                 "class's training rows show on >= min_share of them; else the SVM answers OTHER (svm_reject_pattern)"),
        "mode": "auto",
        "fingers": list(PATTERN_FINGERS),
        "extended_max_deg": float(extended_max_deg),
        "gated_classes": list(PATTERN_GATED),
        "rule": (f"the strictest candidate min_share under which every motion class keeps >= {min_class_acceptance:.0%} "
                 "of its held-out rows accepted with the reject and the gate (a class below that with the reject alone: "
                 f">= {min_class_acceptance:.0%} of the rows it accepts kept by the gate)"),
        "chosen_on": h.how,
        "n_heldout_rows": int(true.size),
        "min_class_acceptance": float(min_class_acceptance),
        "min_kernel_applied": float(min_kernel),
        "candidates": table,
        "min_share": pick["min_share"],
        "heldout_acceptance": pick["acceptance"],
        "heldout_retention": pick["retention"],
        "heldout_acceptance_no_gate": base,
        "met": bool(good),
        "patterns": stored,
        "training_shares": shares,
    }


def describe_pattern_gate(meta: Mapping[str, Any], *, brief: bool = False) -> list[str]:
    """Lines saying what an artifact's finger-pattern gate is (``igate train``, ``igate eval gesture``)."""
    g = meta.get("pattern_gate")
    if not g and brief:
        return ["off"]
    if not g:
        return ["finger-pattern gate: off (the artifact has no pattern_gate: trained before session 7 or with "
                "gesture.svm_pattern_gate = off); motion labels are not checked against finger patterns"]
    pats = ", ".join(f"{c} {'/'.join(v) if v else '(none)'}" for c, v in g["patterns"].items()) or "no motion class to gate"
    if brief:
        return [f"min_share {g['min_share']:g}{'' if g['met'] else ' (not met)'}: {pats}"]
    acc = ", ".join(f"{c} {v:.3f}" for c, v in g["heldout_acceptance"].items())
    return [f"finger-pattern gate: a motion label whose finger pattern (index..little, extended = flexion <= "
            f"{g['extended_max_deg']:g} deg) is not among its class's reads OTHER; min_share {g['min_share']:g} chosen "
            f"automatically on {g['n_heldout_rows']} held-out rows ({g['chosen_on']})"
            + ("" if g["met"] else "; no candidate met the target: the loosest (any pattern seen) is used"),
            f"  allowed patterns per class: {pats}",
            f"  held-out acceptance per class with the reject and the gate: {acc}"]


REJECT_MODES = ("auto", "quantile")
REJECT_CANDIDATES = (0.999, 0.995, 0.99, 0.985, 0.98, 0.975, 0.97, 0.965, 0.96, 0.955, 0.95, 0.94, 0.93, 0.92, 0.9)


def choose_reject_threshold(
    sessions: Sequence[Session], *, feature_variant: str, mirror_left: bool = False, C: float = 10.0,
    gamma: str | float = "scale", keep_quantile: float = 0.99, blocks: int = 4, mode: str = "auto",
    min_class_acceptance: float = 0.95, heldout: "Heldout | None" = None,
) -> dict[str, Any]:
    """The open-set reject threshold(s) on held-out sessions (module docstring); the artifact's ``reject``.

    ``heldout``: the folds' readings already computed (:func:`heldout_readings`, same options)."""
    if not 0.0 < keep_quantile <= 1.0:
        raise TrainError(f"reject keep quantile: expected 0 < q <= 1, got {keep_quantile!r}")
    if mode not in REJECT_MODES:
        raise TrainError(f"reject mode: expected one of {', '.join(REJECT_MODES)}, got {mode!r}")
    if not 0.0 < min_class_acceptance <= 1.0:
        raise TrainError(f"reject min class acceptance: expected 0 < a <= 1, got {min_class_acceptance!r}")
    h = heldout if heldout is not None else heldout_readings(
        sessions, feature_variant=feature_variant, mirror_left=mirror_left, C=C, gamma=gamma, blocks=blocks)
    k, true, pred, how = h.k, h.true, h.pred, h.how
    out: dict[str, Any] = {
        "kind": "min RBF kernel to the winning class's support vectors (k_max); below it the SVM answers OTHER",
        "mode": mode,
        "keep_quantile": float(keep_quantile),
        "chosen_on": how,
        "n_heldout_rows": int(k.size),
    }
    # Every candidate's held-out acceptance per class (shown; the "auto" mode chooses among them).
    table = []
    for q in REJECT_CANDIDATES:
        t = float(np.quantile(k, 1.0 - q))
        table.append({"keep_quantile": q, "min_kernel": t, "acceptance": _heldout_acceptance(true, pred, k, lambda c: t),
                      "retention": _heldout_retention(true, pred, k, lambda c: t)})
    out["candidates"] = table
    if mode == "auto":
        # A class already below the target with no reject at all (its held-out rows are misread,
        # not rejected) is held to the reject's own cost instead: it keeps >= the target share of
        # its correctly read rows.  Every other class must stay >= the target share accepted.
        base = _heldout_acceptance(true, pred, k, lambda c: 0.0)

        def passes(r: dict[str, Any]) -> bool:
            return all((r["acceptance"][c] if base[c] >= min_class_acceptance else r["retention"][c]) >= min_class_acceptance
                       for c in base)

        ok = [r for r in table if passes(r)]
        pick = min(ok, key=lambda r: r["keep_quantile"]) if ok else max(table, key=lambda r: r["keep_quantile"])
        out.update({"rule": (f"the strictest candidate keep quantile under which every class keeps >= "
                             f"{min_class_acceptance:.0%} of its held-out rows accepted (a class below that with no "
                             f"reject: >= {min_class_acceptance:.0%} of its correctly read rows kept)"),
                    "min_class_acceptance": float(min_class_acceptance), "keep_quantile": pick["keep_quantile"],
                    "min_kernel": pick["min_kernel"], "heldout_acceptance": pick["acceptance"],
                    "heldout_retention": pick["retention"], "heldout_acceptance_no_reject": base,
                    "below_target_without_reject": [c for c in base if base[c] < min_class_acceptance], "met": bool(ok)})
        return out
    if mode == "quantile":
        thr = float(np.quantile(k, 1.0 - keep_quantile)) if keep_quantile < 1.0 else float(k.min())
        out["min_kernel"] = thr
        out["heldout_acceptance"] = _heldout_acceptance(true, pred, k, lambda c: thr)
        return out
    raise AssertionError(mode)  # pragma: no cover - validated above


def _heldout_retention(true: np.ndarray, pred: np.ndarray, k: np.ndarray, thr_of) -> dict[str, float]:
    """Per class: the share of its held-out rows read as it that the reject keeps (what the reject costs)."""
    thr = np.array([thr_of(p) for p in pred], dtype=float)
    right = pred == true
    return {c: float(np.mean(k[right & (true == c)] >= thr[right & (true == c)])) if np.any(right & (true == c)) else 1.0
            for c in sorted(set(true.tolist()), key=_label_order)}


def _label_order(g: str) -> int:
    return TRAIN_LABELS.index(g) if g in TRAIN_LABELS else len(TRAIN_LABELS)


def _heldout_acceptance(true: np.ndarray, pred: np.ndarray, k: np.ndarray, thr_of) -> dict[str, float]:
    """Per class: the share of its held-out rows read as it and not rejected (k_max >= the winner's threshold)."""
    thr = np.array([thr_of(p) for p in pred], dtype=float)
    acc = (pred == true) & (k >= thr)
    return {c: float(np.mean(acc[true == c])) for c in sorted(set(true.tolist()), key=_label_order)}


def train_from_config(sessions: Sequence[Session], out_path: str | os.PathLike[str], cfg: Any) -> TrainResult:
    """:func:`train_from_sessions` with a :class:`igate.config.GestureConfig`."""
    return train_from_sessions(
        sessions, out_path, feature_variant=cfg.feature_variant, mirror_left=cfg.mirror_left, C=cfg.svm_C,
        gamma=cfg.svm_gamma, test_fraction=cfg.test_fraction, seed=cfg.split_seed,
        reject_keep_quantile=(cfg.svm_reject_keep_quantile if cfg.svm_reject_keep_quantile > 0 and cfg.svm_reject != "off"
                              else None),
        reject_blocks=cfg.svm_reject_blocks, reject_mode=cfg.svm_reject if cfg.svm_reject != "off" else "auto",
        reject_min_class_acceptance=cfg.svm_reject_min_class_acceptance,
        pattern_gate=cfg.svm_pattern_gate, pattern_extended_max_deg=cfg.svm_pattern_extended_max_deg,
    )


def load_sessions(paths: Sequence[str | os.PathLike[str]]) -> list[Session]:
    """Load session files (``.npz``) or kinivi ``keypoint.csv`` files by extension."""
    from igate.gesture.dataset import load_session  # noqa: PLC0415
    from igate.gesture.importers import import_kinivi_csv  # noqa: PLC0415

    out = []
    for p in paths:
        p = Path(p)
        if p.suffix == ".csv":
            out.append(import_kinivi_csv(p))
        elif p.suffix == ".npz":
            out.append(load_session(p))
        else:
            raise DatasetError(f"{str(p)!r}: expected a session .npz or a kinivi keypoint .csv")
    return out
