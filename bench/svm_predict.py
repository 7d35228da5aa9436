"""One-sample SVM prediction cost: IGate's numpy predictor vs scikit-learn's ``predict``.

Target (issue 4): <= 0.1 ms per prediction for the numpy predictor (the paper's SVM:
0.84 ms).  Fitted on notbowen's 1201 real kinivi rows (42-D), plus a 63-D cost probe
sized like one of the paper's sessions (2800 rows) with random labels, which maximises
the support-vector count (worst case for cost; not an accuracy measurement).

    python -m bench.svm_predict [--repeats 5000] [--quick] [--json-out PATH]
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

import numpy as np

from igate.gesture.features import features_matrix
from igate.gesture.importers import import_kinivi_csv
from igate.gesture.svm import SvmModel, train_svm

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"


def per_call_ms(fn, xs, repeats: int) -> tuple[float, float]:
    for x in xs[:50]:
        fn(x)  # warm up
    samples = []
    for k in range(repeats):
        x = xs[k % len(xs)]
        t0 = time.perf_counter()
        fn(x)
        samples.append((time.perf_counter() - t0) * 1e3)
    samples.sort()
    return statistics.median(samples), samples[int(0.99 * len(samples))]


def bench(name: str, X: np.ndarray, y: np.ndarray, repeats: int) -> dict:
    pipe = train_svm(X, y)
    model = SvmModel.from_pipeline(pipe)
    assert np.array_equal(model.predict(X), pipe.predict(X))
    xs = [X[i] for i in range(len(X))]
    ours = per_call_ms(model.predict_one, xs, repeats)
    theirs = per_call_ms(lambda x: pipe.predict(x[None, :]), xs, repeats)
    n_sv = model.params.support_vectors.shape[0]
    print(f"{name}: {X.shape[1]}-D, {len(set(y))} classes, {n_sv} support vectors")
    print(f"  numpy  predict_one  median {ours[0]:.4f} ms  p99 {ours[1]:.4f} ms  (target <= 0.1 ms)")
    print(f"  sklearn predict     median {theirs[0]:.4f} ms  p99 {theirs[1]:.4f} ms  ({theirs[0] / ours[0]:.1f}x)")
    return {"name": name, "dim": int(X.shape[1]), "classes": len(set(y)), "support_vectors": int(n_sv),
            "numpy_predict_one": {"median_ms": round(ours[0], 5), "p99_ms": round(ours[1], 5)},
            "sklearn_predict": {"median_ms": round(theirs[0], 5), "p99_ms": round(theirs[1], 5)},
            "ratio_median_sklearn_over_numpy": round(theirs[0] / ours[0], 2),
            "target_numpy_median_le_0.1ms": bool(ours[0] <= 0.1)}


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    ap = argparse.ArgumentParser(prog="python -m bench.svm_predict")
    ap.add_argument("--repeats", type=int, default=5000)
    ap.add_argument("--quick", action="store_true", help="1000 repeats")
    ap.add_argument("--json-out", default=None)
    args = ap.parse_args(argv)
    if args.quick:
        args.repeats = 1000
    s = import_kinivi_csv(DATA / "landmarks" / "notbowen_tello7" / "keypoint.csv")
    X = features_matrix("kinivi2d", s.landmarks, s.handedness, False, image_wh_px=(1, 1))
    real = bench("notbowen kinivi2d", X, s.labels, args.repeats)
    # A 63-D model with many support vectors (the paper's regime: ~2700 samples per session):
    # notbowen rows lifted to 63-D with a real z-free layout would be invented data, so use
    # a synthetic cloud sized like a session purely as a cost probe (not for accuracy).
    rng = np.random.default_rng(0)
    Xs = rng.normal(size=(2800, 63))
    ys = np.array(["CENTER", "LEFT", "RIGHT", "UP", "DOWN", "FORWARD", "BACK"])[rng.integers(0, 7, 2800)]
    probe = bench("cost probe 63-D, 2800 rows (random labels: worst-case support-vector count)", Xs, ys, args.repeats)
    if args.json_out:
        from pathlib import Path as _P

        _P(args.json_out).parent.mkdir(parents=True, exist_ok=True)
        _P(args.json_out).write_text(json.dumps({"bench": "svm_predict", "repeats": args.repeats,
                                                 "notbowen": real, "probe_63d_2800": probe}, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
