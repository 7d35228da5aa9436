"""Command intent (issue 17) on a non-vocabulary set: the classifiers as shipped, per pose.

For each classifier trained on ALL its data (what a user flies): the rule as configured,
notbowen's SVM (42-D kinivi2d, with the shipped public OTHER rows of
``tests/gesture/data/other_train_*.npz``, reject chosen by ``igate train``) and the demo's
SVM (``igate.demo.training``), the false-command rate (motion answers / hand frames; each
still read ``intent_eval.STILL_READINGS`` times) with its Wilson 95% interval, split by the
``pose`` of each row (``meta["rows"]``); with ``--pointing FILE`` (a vocabulary session of
stills) the acceptance on it too.  The blocked protocols (models that never saw the held-out
block) are ``igate eval gesture ... --blocks 4 --nonvocab FILE``.

Each SVM is read twice: as trained (finger-pattern gate on, session 7) and the same model
with the gate off (``pattern_gate=None``: the numbers of before the gate), so one run gives
before and after.

    python -m bench.intent_blind --nonvocab FILE [--nonvocab FILE] [--pointing FILE] [--demo-session FILE]
"""

from __future__ import annotations

import argparse
import os
import tempfile
from collections import Counter
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
DATA = Path(os.environ.get("IGATE_SHARED_DATA", ROOT.parent / "shared" / "data"))
OTHER_TRAIN = ("other_train_photos.npz", "other_train_fists_kazuhito00.npz", "other_train_video.npz")


def _fcr_line(name: str, pred: np.ndarray, poses: list[str]) -> list[str]:
    from igate.analysis import stats
    from igate.analysis.intent_eval import MOTION

    out = []
    motion = np.isin(pred, MOTION)
    k, n = int(motion.sum()), int(motion.size)
    lo, hi = stats.wilson_interval(k, n)
    out.append(f"{name}: false commands {k} / {n} = {k / n:.3f} [Wilson 95% {lo:.3f}, {hi:.3f}]; "
               f"answers {dict(Counter(pred.tolist()))}")
    for pose in sorted(set(poses)):
        m = np.array([p == pose for p in poses])
        kk, nn = int(motion[m].sum()), int(m.sum())
        lo, hi = stats.wilson_interval(kk, nn)
        out.append(f"    {pose}: {kk} / {nn} = {kk / nn:.3f} [{lo:.3f}, {hi:.3f}]")
    return out


def _gate_off(clf):
    """The same SVM, reject and all, without its finger-pattern gate."""
    from igate.gesture.svm import SvmClassifier

    return SvmClassifier(clf.model, feature_variant=clf.feature_variant, mirror_left=clf.mirror_left,
                         image_wh_px=clf.image_wh_px, reject_min_kernel=clf.reject_min_kernel)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--nonvocab", action="append", required=True, help="session file of non-vocabulary stills")
    ap.add_argument("--pointing", help="session file of vocabulary stills (acceptance)")
    ap.add_argument("--demo-session", help="the demo's training session already rendered (python -m "
                                           "igate.demo.training OUT.npz); default: render it (~50 s)")
    a = ap.parse_args(argv)
    from igate.analysis.intent_eval import STILL_READINGS, acceptance, read_session
    from igate.config import GestureConfig
    from igate.demo.training import train_demo_svm
    from igate.gesture.dataset import concat_sessions, load_session
    from igate.gesture.importers import import_kinivi_csv
    from igate.gesture.rule import RuleClassifier
    from igate.gesture.svm import SvmClassifier
    from igate.gesture.train import train_from_sessions

    sessions = [load_session(p) for p in a.nonvocab]
    nv = sessions[0] if len(sessions) == 1 else concat_sessions(sessions, meta={
        "session_id": "+".join(s.name for s in sessions), "rows": [r for s in sessions for r in s.meta["rows"]]})
    poses = [r["pose"] for r in nv.meta["rows"] for _ in range(STILL_READINGS)]
    voc = load_session(a.pointing) if a.pointing else None
    with tempfile.TemporaryDirectory() as d:
        nb = import_kinivi_csv(DATA / "landmarks" / "notbowen_tello7" / "keypoint.csv")
        aux = [load_session(ROOT / "tests" / "gesture" / "data" / n) for n in OTHER_TRAIN]
        res = train_from_sessions([nb, *aux], Path(d) / "nb.npz", feature_variant="kinivi2d")
        nbclf = SvmClassifier.from_artifact(str(res.path))
        nbname = f"notbowen SVM + public OTHER rows (reject keep {res.metadata['reject']['keep_quantile']:g}, auto)"
        clfs = {"rule": RuleClassifier.from_config(GestureConfig()), nbname: nbclf,
                nbname + ", finger-pattern gate off": _gate_off(nbclf)}
        demo_sess = load_session(a.demo_session) if a.demo_session else None
        demo = SvmClassifier.from_artifact(str(train_demo_svm(Path(d) / "demo.npz", session=demo_sess)))
        clfs["demo SVM as shipped"] = demo
        clfs["demo SVM as shipped, finger-pattern gate off"] = _gate_off(demo)
        lines = [f"non-vocabulary set: {', '.join(s.name for s in sessions)}: {nv.n} stills x {STILL_READINGS} readings"]
        for name, clf in clfs.items():
            _, pred, _ = read_session(clf, nv)
            lines += _fcr_line(name, pred, poses)
            if voc is not None:
                t, p, _ = read_session(clf, voc)
                acc = acceptance(t, p, vocab=("UP", "DOWN", "LEFT", "RIGHT"))
                per = ", ".join(f"{c} {v['accepted']:.3f} ({v['n']})" for c, v in acc["per_class"].items())
                lines.append(f"    vocabulary acceptance on {voc.name}: {acc['rate']:.3f} of {acc['n']} readings — {per}")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
