"""Command intent (issue 17): vocabulary acceptance beside the false-command rate.

``false_command_rate`` = the share of **non-vocabulary hand frames** that produce a motion
command (a label among LEFT, RIGHT, UP, DOWN, FORWARD, BACK; CENTER is a hover and OTHER
is "not a gesture", neither moves the aircraft).  ``acceptance`` = the share of
vocabulary frames read as their own label.  Both on data disjoint from what the rule's
pose constants and the SVM's reject threshold were chosen on:

* **rule**: the constants were chosen on the bundled pointing photo, Google's victory /
  thumbs samples and the full Kazuhito00 file (``igate.gesture.pose``); it is scored on the sessions given (e.g.
  notbowen's rows) and the non-vocabulary sessions.  The rule's vocabulary in a static
  dataset is UP, DOWN, LEFT, RIGHT and CENTER: its FORWARD/BACK are depth changes over
  time, which a labelled still pose cannot show, so rows cued FORWARD/BACK are excluded
  from its acceptance (and reported as excluded).
* **svm**: blocked leave-one-"session"-out: each vocabulary session is cut into ``blocks``
  contiguous per-class blocks (``split_contiguous``; with several sessions, the sessions
  themselves are the folds); each fold's model is trained — reject threshold included,
  chosen on that fold's own training blocks only — without the held-out block, scored
  on it, and every fold's model reads every non-vocabulary frame.  Auxiliary training
  sessions (``other_train_sessions``: public non-vocabulary hands as OTHER, disjoint from
  the non-vocabulary sessions) join every fold's training.

The rule's **defined acceptance set** (issue 17): a row cued UP/DOWN/LEFT/RIGHT counts only
if its hand is a pointing hand, a row cued CENTER only if it is an open palm, judged by
:func:`tip_pose` — a landmark test independent of the rule's joint angles (a finger is
extended when its tip lies farther from the wrist than its PIP joint, in 2-D), checked
against labelled public rows (the full Kazuhito00 file: the little finger reads extended on
98.9% of its Open rows and on 4.9% / 4.2% of its Pointer / Close rows; middle and ring read
curled on 86% / 95% of Pointer / Close rows, extended on 99% of Open rows).  A pointing
rule must not accept a hand with its little finger out (horns), so rows cued as a
direction whose hand is not pointing by this test are excluded and counted.  Acceptance
on every cued row is reported beside it.

Depth channel on static rows: rows imported from the kinivi format carry no absolute hand
size (each row is divided by its own max |value|), and their row order crosses recording
cuts; the rule's Δs between such rows is not a depth change (on notbowen's Up rows 15 of
the 16 |Δs| > θ_scale readings fall within 5 rows after a jump of > 5x the median
row-to-row landmark change).  So their acceptance is read with the depth channel off
(``acceptance``), and as deployed beside it (``acceptance_depth_on``).  Stills (below)
repeat one reading, so their Δs is 0 either way.

Rows are fed in order to one classifier per session (the rule's pose hysteresis and
smoothing run as live), reset at class changes (a new cue).  A session whose metadata
says its rows are independent stills (``meta["rows"]``, the shipped non-vocabulary set)
is read as each still held for ``still_readings`` consecutive readings, and every
reading counts.  Per-reading cost (median µs, ``time.perf_counter``) is reported too.
"""

from __future__ import annotations

import time
from typing import Any, Sequence

import numpy as np

from igate.gesture.labels import GESTURES, OTHER

MOTION: tuple[str, ...] = tuple(g for g in GESTURES if g != "CENTER")
RULE_STATIC_VOCAB: tuple[str, ...] = ("UP", "DOWN", "LEFT", "RIGHT", "CENTER")
STILL_READINGS = 3  # a still photo read as a hand held for 3 readings (200 ms at 15 Hz)


def _is_stills(session: Any) -> bool:
    return isinstance(session.meta.get("rows"), list)


def read_session(clf: Any, session: Any, *, still_readings: int = STILL_READINGS) -> tuple[np.ndarray, np.ndarray, list[float]]:
    """(true label per reading, predicted label per reading, per-reading cost in µs)."""
    from igate.perception.hands import hand_reading_from_landmarks  # noqa: PLC0415

    wh = session.image_wh_px
    true, pred, cost = [], [], []
    stills = _is_stills(session)
    prev = None
    t = 0.0
    for i in range(session.n):
        lm = session.landmarks[i]
        lab = str(session.labels[i])
        if stills or lab != prev:
            clf.reset()
        prev = lab
        reading = hand_reading_from_landmarks(lm, handedness=str(session.handedness[i]), score=1.0, seq=i, t_rx=t,
                                              image_wh_px=wh)
        for _ in range(still_readings if stills else 1):
            t += 1.0 / 15.0
            t0 = time.perf_counter()
            p = clf.update(reading, t_s=t)
            cost.append((time.perf_counter() - t0) * 1e6)
            true.append(lab)
            pred.append(p.label)
    return np.array(true), np.array(pred), cost


def false_command_rate(pred: np.ndarray) -> dict[str, Any]:
    pred = np.asarray(pred).astype(str)
    n = int(pred.size)
    k = int(np.isin(pred, MOTION).sum())
    from igate.analysis import stats  # noqa: PLC0415

    lo, hi = stats.wilson_interval(k, n) if n else (None, None)
    labels, counts = np.unique(pred, return_counts=True)
    return {"rate": k / n if n else None, "motion_frames": k, "n_frames": n, "wilson95": [lo, hi],
            "answers": {str(a): int(c) for a, c in zip(labels, counts)}}


def acceptance(true: np.ndarray, pred: np.ndarray, *, vocab: Sequence[str]) -> dict[str, Any]:
    true, pred = np.asarray(true).astype(str), np.asarray(pred).astype(str)
    m = np.isin(true, list(vocab))
    per = {}
    for c in vocab:
        mc = true == c
        if mc.any():
            u, k = np.unique(pred[mc], return_counts=True)
            per[c] = {"accepted": float(np.mean(pred[mc] == c)), "n": int(mc.sum()),
                      "answers": {str(a): int(b) for a, b in zip(u, k)}}
    return {"rate": float(np.mean(pred[m] == true[m])) if m.any() else None, "n": int(m.sum()),
            "per_class": per, "excluded": {c: int(np.sum(true == c)) for c in sorted(set(true.tolist()) - set(vocab))}}


# MediaPipe landmark indices: (tip, PIP) per finger, index to little finger.
_TIP_PIP = ((8, 6), (12, 10), (16, 14), (20, 18))
_POSE_OF_LABEL = {"UP": "pointing", "DOWN": "pointing", "LEFT": "pointing", "RIGHT": "pointing", "CENTER": "palm"}


def tip_pose(landmarks: np.ndarray, *, image_wh_px: tuple[int, int] | None = None) -> str:
    """"pointing" (index extended, the other three curled), "palm" (all four extended) or "other".

    A finger is extended when its tip is farther from the wrist than its PIP joint (2-D,
    pixel units): the common finger-counting test, independent of the rule's joint angles.
    """
    w, h = image_wh_px or (1, 1)
    p = np.asarray(landmarks, dtype=np.float64)[:, :2] * np.array([float(w), float(h)])
    d = np.hypot(*(p - p[0]).T)
    ext = [bool(d[t] > d[j]) for t, j in _TIP_PIP]
    if ext[0] and not any(ext[1:]):
        return "pointing"
    if all(ext):
        return "palm"
    return "other"


def defined_set_mask(session: Any) -> np.ndarray:
    """Rows whose :func:`tip_pose` is the pose their label names (UP/DOWN/LEFT/RIGHT: pointing; CENTER: palm)."""
    wh = session.image_wh_px
    return np.array([_POSE_OF_LABEL.get(str(lab)) == tip_pose(lm, image_wh_px=wh)
                     for lm, lab in zip(session.landmarks, session.labels)], dtype=bool)


def _has_no_scale(session: Any) -> bool:
    return str(session.meta.get("source", "")) == "kinivi_keypoint_csv"


def rotated_lateral_session(session: Any, deg: float) -> Any:
    """UP/DOWN rows of a 2-D session rotated in-plane by ``deg`` (counter-clockwise on screen),
    relabelled by where the finger then points (+90: UP -> LEFT, DOWN -> RIGHT; -90 the reverse).

    An exact transform of 2-D rows (what rotating the camera image does to x, y), used because
    notbowen's own Left/Right rows are not pointing hands: it tests the rule's lateral reading
    on real pointing hands.  The joint angles are invariant to it, so it does not re-test the
    pose gate.
    """
    import dataclasses  # noqa: PLC0415

    maps = {90.0: {"UP": "LEFT", "DOWN": "RIGHT"}, -90.0: {"UP": "RIGHT", "DOWN": "LEFT"}}
    if float(deg) not in maps:
        raise ValueError(f"rotated_lateral_session: deg must be +90 or -90, got {deg!r}")
    idx = np.flatnonzero(np.isin(session.labels, ["UP", "DOWN"]))
    sub = session.subset(idx)
    a = np.radians(float(deg))
    rot = np.array([[np.cos(a), np.sin(a)], [-np.sin(a), np.cos(a)]])  # y points down
    lms = sub.landmarks.copy()
    lms[:, :, :2] = lms[:, :, :2] @ rot.T
    return dataclasses.replace(sub, landmarks=lms, labels=np.array([maps[float(deg)][str(x)] for x in sub.labels]))


def _median(xs: list[float]) -> float | None:
    return float(np.median(xs)) if xs else None


def evaluate_rule(vocab_sessions: Sequence[Any], nonvocab_sessions: Sequence[Any], *, gesture_cfg: Any) -> dict[str, Any]:
    from igate.gesture.rule import RuleClassifier  # noqa: PLC0415

    import dataclasses  # noqa: PLC0415

    out: dict[str, Any] = {"chosen_on": "bundled pointing_up photo + Google victory/thumbs samples; the index's "
                                        "MCP / PIP+DIP split on the full Kazuhito00 keypoint.csv (igate.gesture.pose)"}
    costs: list[float] = []
    acc, acc_all, acc_on, depth, lateral = {}, {}, {}, {}, {}
    for s in vocab_sessions:
        t_on, p_on, c = read_session(RuleClassifier.from_config(gesture_cfg), s)
        costs += c
        if _has_no_scale(s):
            off = dataclasses.replace(gesture_cfg, theta_scale=float("inf"))
            t, p, c = read_session(RuleClassifier.from_config(off), s)
            costs += c
            depth[s.name] = "off (kinivi rows carry no hand size; module docstring)"
        else:
            t, p = t_on, p_on
            depth[s.name] = "on"
        # One reading per row here (rows are not stills), so the mask indexes readings.
        # Rows cued outside the static vocabulary (FORWARD/BACK) stay in, to be counted as excluded.
        m = (defined_set_mask(s) | ~np.isin(t, RULE_STATIC_VOCAB)) if not _is_stills(s) else np.ones(len(t), dtype=bool)
        acc[s.name] = acceptance(t[m], p[m], vocab=RULE_STATIC_VOCAB)
        acc[s.name]["not_in_defined_set"] = {c: int(np.sum((t == c) & ~m)) for c in RULE_STATIC_VOCAB if np.any(t == c)}
        acc_all[s.name] = acceptance(t, p, vocab=RULE_STATIC_VOCAB)
        acc_on[s.name] = acceptance(t_on[m], p_on[m], vocab=RULE_STATIC_VOCAB)
        if _has_no_scale(s) and np.isin(s.labels, ["UP", "DOWN"]).any():
            off = dataclasses.replace(gesture_cfg, theta_scale=float("inf"))
            ts, ps = [], []
            for deg in (90.0, -90.0):
                r = rotated_lateral_session(s, deg)
                tr, pr, c = read_session(RuleClassifier.from_config(off), r)
                costs += c
                keep = defined_set_mask(dataclasses.replace(r, labels=np.where(np.isin(r.labels, ["LEFT", "RIGHT"]), "UP",
                                                                              r.labels)))
                ts.append(tr[keep])
                ps.append(pr[keep])
            lateral[s.name] = acceptance(np.concatenate(ts), np.concatenate(ps), vocab=("LEFT", "RIGHT"))
    out["defined_set"] = ("rows whose tip_pose is the pose their label names (UP/DOWN/LEFT/RIGHT pointing, CENTER "
                          "open palm); igate.analysis.intent_eval")
    out["acceptance"] = acc
    out["acceptance_all_cued_rows"] = acc_all
    out["acceptance_depth_on"] = acc_on
    out["depth_channel"] = depth
    if lateral:
        out["lateral_from_rotated_rows"] = lateral
        out["lateral_note"] = ("the session's pointing UP/DOWN rows (defined set) rotated +-90 deg in-plane, read with the "
                               "depth channel off: the rule's lateral reading on real pointing hands (rotated_lateral_session)")
    preds = []
    for s in nonvocab_sessions:
        _, p, c = read_session(RuleClassifier.from_config(gesture_cfg), s)
        costs += c
        preds.append(p)
    out["false_command"] = false_command_rate(np.concatenate(preds)) if preds else None
    out["us_per_reading_median"] = _median(costs)
    return out


def evaluate_svm(vocab_sessions: Sequence[Any], nonvocab_sessions: Sequence[Any], *, gesture_cfg: Any, blocks: int,
                 work_dir: Any, other_train_sessions: Sequence[Any] = ()) -> dict[str, Any]:
    from pathlib import Path  # noqa: PLC0415

    from igate.gesture.dataset import split_contiguous  # noqa: PLC0415
    from igate.gesture.svm import SvmClassifier  # noqa: PLC0415
    from igate.gesture.train import train_from_config  # noqa: PLC0415

    import dataclasses  # noqa: PLC0415

    folds = list(vocab_sessions) if len(vocab_sessions) >= 2 else split_contiguous(vocab_sessions[0], blocks)
    variant = gesture_cfg.feature_variant
    if any(not s.has_depth for s in vocab_sessions) and variant != "kinivi2d":
        variant = "kinivi2d"
    from igate.gesture.train import describe_pattern_gate  # noqa: PLC0415

    true_all, pred_all, nv_all, costs, thresholds, keep_q, gates = [], [], [], [], [], [], []
    for i, test in enumerate(folds):
        train = [f for j, f in enumerate(folds) if j != i] + list(other_train_sessions)
        path = Path(work_dir) / f"intent-fold{i}.npz"
        res = train_from_config(train, path, dataclasses.replace(gesture_cfg, feature_variant=variant))
        thresholds.append((res.metadata.get("reject") or {}).get("min_kernel"))
        keep_q.append((res.metadata.get("reject") or {}).get("keep_quantile"))
        gates.append(describe_pattern_gate(res.metadata, brief=True)[0])
        clf = SvmClassifier.from_artifact(str(path))
        t, p, c = read_session(clf, test)
        true_all.append(t)
        pred_all.append(p)
        costs += c
        for s in nonvocab_sessions:
            _, p, c = read_session(clf, s)
            nv_all.append(p)
            costs += c
    vocab = sorted(set(np.concatenate(true_all).tolist()) - {OTHER}, key=list(GESTURES).index)
    return {
        "protocol": (f"leave-one-session-out over {len(folds)} sessions" if len(vocab_sessions) >= 2 else
                     f"blocked leave-one-out over {blocks} contiguous per-class blocks of {vocab_sessions[0].name!r}"),
        "feature_variant": variant,
        "other_train_sessions": [s.name for s in other_train_sessions],
        "reject_mode": gesture_cfg.svm_reject if gesture_cfg.svm_reject_keep_quantile > 0 else "off",
        "reject_chosen_on": "each fold's own training blocks/sessions only (igate.gesture.train.choose_reject_threshold)",
        "reject_min_kernel_per_fold": thresholds,
        "reject_keep_quantile_per_fold": keep_q,
        "pattern_gate_per_fold": gates,
        "acceptance": acceptance(np.concatenate(true_all), np.concatenate(pred_all), vocab=vocab),
        "false_command": false_command_rate(np.concatenate(nv_all)) if nv_all else None,
        "us_per_reading_median": _median(costs),
    }


def evaluate_intent(vocab_sessions: Sequence[Any], nonvocab_sessions: Sequence[Any], *, gesture_cfg: Any, blocks: int,
                    work_dir: Any, other_train_sessions: Sequence[Any] = ()) -> dict[str, Any]:
    """Both classifiers (module docstring); dataset ``Session`` objects in, a JSON-ready dict out."""
    return {
        "targets": {"false_command_rate_max": 0.01, "acceptance_min": 0.95, "us_per_reading_max": 100.0},
        "nonvocab_sessions": [s.name for s in nonvocab_sessions],
        "rule": evaluate_rule(vocab_sessions, nonvocab_sessions, gesture_cfg=gesture_cfg),
        "svm": evaluate_svm(vocab_sessions, nonvocab_sessions, gesture_cfg=gesture_cfg, blocks=blocks, work_dir=work_dir,
                            other_train_sessions=other_train_sessions)
        if vocab_sessions else None,
    }
