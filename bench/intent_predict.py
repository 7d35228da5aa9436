"""Per-reading cost of the command-intent classifiers (issue 17 target: <= 0.1 ms each).

Interleaved in one run, the same real readings for every condition (round-robin, so
load drifts hit all conditions alike): the rule as deployed in the paper
(``intent=False``), the rule with the pointing-pose gate (joint angles + hysteresis),
the demo SVM (63-D image features, 8 classes incl. OTHER, open-set reject), the
notbowen SVM (42-D kinivi2d) and the same with the public OTHER rows of
``tests/gesture/data/other_train_*.npz`` (more support vectors) — each through ``update(reading)``, the call the runtime
makes.  Session 7: the demo SVM also with its finger-pattern gate off, and the gate's own
work (``finger_pattern`` on the reading) alone: the gate computes it only for a motion
label, so the worst case per reading is the SVM plus that.  Readings: the shipped non-vocabulary landmarks (tests/gesture/data) and
notbowen's rows.  Reports medians and p99 in µs, the ratio to the paper's rule, CPU and
load average.

    python -m bench.intent_predict [--repeats 3000]
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
DATA = Path(os.environ.get("IGATE_SHARED_DATA", ROOT.parent / "shared" / "data"))


class _PatternOnly:
    def __init__(self, ext: float) -> None:
        self.ext = ext

    def update(self, reading, *, t_s: float) -> int:
        from igate.gesture.svm import finger_pattern

        return finger_pattern(reading.landmarks_norm, image_wh_px=reading.image_wh_px, extended_max_deg=self.ext)


class _Always:
    """The SVM's update plus the gate's finger pattern on every reading: the worst case (the
    gate computes it only when the SVM answers a motion label that passed the reject)."""

    def __init__(self, clf) -> None:
        self.clf, self.p = clf, _PatternOnly(clf.pattern_extended_max_deg)

    def update(self, reading, *, t_s: float):
        self.p.update(reading, t_s=t_s)
        return self.clf.update(reading, t_s=t_s)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=3000)
    a = ap.parse_args(argv)
    from igate.config import GestureConfig
    from igate.demo.training import train_demo_svm
    from igate.gesture.dataset import load_session
    from igate.gesture.importers import import_kinivi_csv
    from igate.gesture.rule import RuleClassifier
    from igate.gesture.svm import SvmClassifier
    from igate.gesture.train import train_from_sessions
    from igate.perception.hands import hand_reading_from_landmarks

    nv = load_session(ROOT / "tests" / "gesture" / "data" / "nonvocab_hands.npz")
    nb = import_kinivi_csv(DATA / "landmarks" / "notbowen_tello7" / "keypoint.csv")
    readings = [hand_reading_from_landmarks(lm, handedness="Right", score=1.0, seq=i, t_rx=0.0, image_wh_px=(960, 720))
                for i, lm in enumerate(nv.landmarks)]
    with tempfile.TemporaryDirectory() as d:
        demo = SvmClassifier.from_artifact(str(train_demo_svm(Path(d) / "demo.npz")))
        res = train_from_sessions([nb], Path(d) / "nb.npz", feature_variant="kinivi2d")
        nbsvm = SvmClassifier.from_artifact(str(res.path))
        # Issue 17: with OTHER rows of public non-vocabulary hands and the reject at 97%.
        aux = [load_session(ROOT / "tests" / "gesture" / "data" / n)
               for n in ("other_train_photos.npz", "other_train_fists_kazuhito00.npz")]
        res = train_from_sessions([nb, *aux], Path(d) / "nb-other.npz", feature_variant="kinivi2d",
                                  reject_mode="quantile", reject_keep_quantile=0.97)
        nbother = SvmClassifier.from_artifact(str(res.path))
    cfg = GestureConfig()
    conds = {
        "rule (paper, intent=False)": RuleClassifier(intent=False),
        "rule (pointing-pose gate)": RuleClassifier.from_config(cfg),
        "svm demo (63-D, 8 classes, reject, finger-pattern gate)": demo,
        "svm demo, gate off": SvmClassifier(demo.model, feature_variant="image", reject_min_kernel=demo.reject_min_kernel),
        "finger pattern alone (the gate's work)": _PatternOnly(demo.pattern_extended_max_deg),
        "svm demo + finger pattern on every reading (upper bound)": _Always(demo),
        "svm notbowen (42-D kinivi2d, reject, finger-pattern gate)": nbsvm,
        "svm notbowen + finger pattern on every reading (upper bound)": _Always(nbsvm),
        "svm notbowen + public OTHER rows (reject 97%)": nbother,
    }
    samples: dict[str, list[float]] = {k: [] for k in conds}
    for k in range(a.repeats + 50):
        r = readings[k % len(readings)]
        for name, clf in conds.items():
            t0 = time.perf_counter()
            clf.update(r, t_s=k / 15.0)
            dt = (time.perf_counter() - t0) * 1e6
            if k >= 50:
                samples[name].append(dt)
    base = statistics.median(samples["rule (paper, intent=False)"])
    print(f"CPU: {platform.processor() or platform.machine()}, {os.cpu_count()} cores; "
          f"loadavg {open('/proc/loadavg').read().split()[:3]}; repeats {a.repeats}")
    print("| condition | median us | p99 us | x paper rule |")
    print("|---|---:|---:|---:|")
    for name, xs in samples.items():
        xs.sort()
        med = statistics.median(xs)
        print(f"| {name} | {med:.1f} | {xs[int(0.99 * len(xs))]:.1f} | {med / base:.2f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
