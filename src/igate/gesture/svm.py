"""The RBF-SVM: scikit-learn for fitting, a numpy predictor for running.

Fitting (:func:`train_svm`): ``StandardScaler`` + ``SVC(kernel="rbf", C=10,
gamma="scale")`` over the seven classes (paper §III-B).  ``probability=True`` is never
used: its internal 5-fold Platt calibration refits the model and changes the decision
boundary.

Running (:class:`SvmModel`): the fitted parameters only — scaler mean/scale, support
vectors, dual coefficients, intercepts, gamma, classes, support counts — in the libsvm
convention (for ``i < j`` the pair's decision is
``Σ_{sv∈i} α^{j-1}_sv K + Σ_{sv∈j} α^{i}_sv K − ρ_ij``; > 0 votes ``i``, else ``j``;
the most votes wins, ties to the lower class index).  That is exactly libsvm's
``svm_predict``, so labels equal scikit-learn's (``tests/gesture/test_svm.py`` checks
every row of real training and test data).  The per-pair coefficients are packed
into one dense (pairs × support vectors) matrix so a prediction is two mat-vecs and an
``exp`` (~tens of µs; ``bench/svm_predict.py``).

Confidence = one-vs-one vote share ``votes / (k − 1)`` (1.0 = unanimous); ``margin`` =
the winner's scikit-learn ``ovr`` decision value minus the runner-up's.

Rejection (issue 17: only a deliberate gesture of the vocabulary commands):

* **an OTHER class**: when the training data has rows labelled ``OTHER`` (hands that are
  not gestures), it is an ordinary class, and a prediction of it is the "not a
  gesture" answer (``reason`` ``svm_class_other``);
* **an open-set reject**: an input far from every class is OTHER (``svm_reject_far``).
  "Far" is measured by the RBF kernel itself: ``k_max`` = the largest kernel value
  ``exp(−γ‖z − sv‖²)`` between the standardised input and the support vectors of the
  winning class (1 = on a support vector, → 0 far away; it is already computed for the
  decision, so it costs one ``max``).  The input is rejected when ``k_max`` is below the
  artifact's ``reject.min_kernel``, chosen on held-out sessions by ``igate train``
  (:func:`igate.gesture.train.choose_reject_threshold`).
* **a finger-pattern gate** (session 7): a motion label (not ``CENTER``, not ``OTHER``)
  whose hand shows a finger pattern its class's training rows never showed (at a minimum
  share) is OTHER (``svm_reject_pattern``).  The pattern is 4 bits, index..little finger
  (thumb excluded: people point with it tucked or out), a finger *extended* when its total
  flexion (MCP + PIP + DIP, :func:`igate.gesture.features.digit_joint_angles_deg`: scale-
  and rotation-invariant) is <= ``extended_max_deg``.  Why: the kernel reject cannot tell
  horns (index + little finger out) from the pointing hand they sit next to in feature
  space; their finger patterns differ by one bit.  The allowed patterns per class are
  learned by ``igate train`` (:func:`igate.gesture.train.choose_pattern_gate`) and stored
  in the artifact's ``pattern_gate``; an artifact without it has the gate off.  Checked
  after the kernel reject, and only for a motion label, so it adds the joint angles
  (~17 us unloaded, :func:`finger_pattern`) only where it can change the answer.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from igate.config import GestureConfig
from igate.gesture.features import DIGIT_CHAINS, FeatureError, features_for
from igate.gesture.labels import GESTURES, NONE, OTHER
from igate.gesture.prediction import GesturePrediction
from igate.perception.types import HandReading


class SvmError(ValueError):
    """Bad training data or parameters for the SVM."""


#: The pattern's fingers, bit 0 first (the thumb is not in it: people point with it tucked or out).
PATTERN_FINGERS: tuple[str, ...] = ("index", "middle", "ring", "little")
#: Classes the finger-pattern gate applies to: the motion commands (CENTER and OTHER never move).
PATTERN_GATED: tuple[str, ...] = tuple(g for g in GESTURES if g != "CENTER")
_N_PATTERNS = 1 << len(PATTERN_FINGERS)
#: The config's default "extended" limit (``gesture.svm_pattern_extended_max_deg``), for callers
#: that do not pass one (one source of truth: not a number of this module's own).
DEFAULT_EXTENDED_MAX_DEG: float = GestureConfig().svm_pattern_extended_max_deg


def check_extended_max_deg(deg: float) -> float:
    """The config's bounds for the limit (0 < deg <= 359), as one check for training and flight."""
    if not (np.isfinite(deg) and 0.0 < float(deg) <= 359.0):
        raise SvmError(f"finger-pattern extended_max_deg: expected 0 < deg <= 359, got {deg!r}")
    return float(deg)
_FINGER_CHAINS = tuple(DIGIT_CHAINS[d] for d in ("index", "middle", "ring", "pinky"))  # wrist..tip per finger


def finger_pattern(landmarks_norm: np.ndarray, *, image_wh_px: tuple[int, int] | None, extended_max_deg: float) -> int:
    """The 4-bit finger pattern of one hand: bit i set = finger ``PATTERN_FINGERS[i]`` extended
    (total flexion <= ``extended_max_deg``).

    The flexion is :func:`igate.gesture.features.digit_joint_angles_deg`'s row sum for the
    four fingers (same units and invariances: points in px, z with x's scale, 2-D rows in the
    image plane), computed on Python floats: 12 angles are too few for numpy's per-call
    overhead (~17 us against ~30 us for the numpy function, which also does the thumb), and
    this runs per reading in flight (``tests/gesture/test_svm_pattern.py`` checks both give
    the same patterns on real rows).
    """
    lm = np.asarray(landmarks_norm, dtype=np.float64)
    if lm.shape != (21, 3):
        raise SvmError(f"landmarks_norm: expected shape (21, 3), got {lm.shape}")
    w, h = (1.0, 1.0) if image_wh_px is None else (float(image_wh_px[0]), float(image_wh_px[1]))
    pts = lm.tolist()
    zw = w if all(math.isfinite(p[2]) for p in pts) else 0.0  # 2-D rows: angles in the image plane
    limit = math.radians(extended_max_deg)
    out = 0
    for bit, chain in enumerate(_FINGER_CHAINS):
        q = [(pts[i][0] * w, pts[i][1] * h, pts[i][2] * zw if zw else 0.0) for i in chain]
        seg = [(b[0] - a[0], b[1] - a[1], b[2] - a[2]) for a, b in zip(q, q[1:])]
        total = 0.0
        for a, b in zip(seg, seg[1:]):
            n = math.sqrt((a[0] * a[0] + a[1] * a[1] + a[2] * a[2]) * (b[0] * b[0] + b[1] * b[1] + b[2] * b[2]))
            c = (a[0] * b[0] + a[1] * b[1] + a[2] * b[2]) / max(n, 1e-12)
            total += math.acos(min(1.0, max(-1.0, c)))
        if total <= limit:
            out |= 1 << bit
    return out


def finger_patterns(landmarks: np.ndarray, *, image_wh_px: tuple[int, int] | None, extended_max_deg: float) -> np.ndarray:
    """:func:`finger_pattern` of each of ``landmarks`` (n, 21, 3): (n,) int64."""
    lms = np.asarray(landmarks, dtype=np.float64)
    return np.array([finger_pattern(lm, image_wh_px=image_wh_px, extended_max_deg=extended_max_deg) for lm in lms],
                    dtype=np.int64).reshape(-1)


def pattern_name(pattern: int) -> str:
    """``"index+little"`` for bits 0 and 3; ``"none"`` for a fist (no finger extended)."""
    if not 0 <= int(pattern) < _N_PATTERNS:
        raise SvmError(f"finger pattern: expected 0..{_N_PATTERNS - 1}, got {pattern!r}")
    names = [f for i, f in enumerate(PATTERN_FINGERS) if int(pattern) >> i & 1]
    return "+".join(names) if names else "none"


def parse_pattern(name: str) -> int:
    """The inverse of :func:`pattern_name`."""
    if name == "none":
        return 0
    out = 0
    for part in str(name).split("+"):
        if part not in PATTERN_FINGERS:
            raise SvmError(f"finger pattern {name!r}: {part!r} is not one of {', '.join(PATTERN_FINGERS)} (or 'none')")
        out |= 1 << PATTERN_FINGERS.index(part)
    return out


def parse_gamma(gamma: str | float) -> str | float:
    """'scale' | 'auto' | a positive number (also given as a string, as in the config)."""
    if isinstance(gamma, str):
        if gamma in ("scale", "auto"):
            return gamma
        try:
            gamma = float(gamma)
        except ValueError:
            raise SvmError(f"gamma: expected 'scale', 'auto' or a positive number, got {gamma!r}") from None
    if not (isinstance(gamma, (int, float)) and gamma > 0 and np.isfinite(gamma)):
        raise SvmError(f"gamma: expected 'scale', 'auto' or a positive number, got {gamma!r}")
    return float(gamma)


def train_svm(X: np.ndarray, y: Sequence[str] | np.ndarray, *, C: float = 10.0, gamma: str | float = "scale") -> Any:
    """Fit ``StandardScaler → SVC(rbf)`` and return the scikit-learn ``Pipeline``."""
    from sklearn.pipeline import Pipeline  # noqa: PLC0415 - sklearn import is slow; training only
    from sklearn.preprocessing import StandardScaler  # noqa: PLC0415
    from sklearn.svm import SVC  # noqa: PLC0415

    X = np.asarray(X, dtype=np.float64)
    y = np.asarray(y)
    if X.ndim != 2 or X.shape[0] == 0:
        raise SvmError(f"X: expected a non-empty (n_samples, n_features) matrix, got shape {X.shape}")
    if y.shape != (X.shape[0],):
        raise SvmError(f"y: expected {X.shape[0]} labels, got shape {y.shape}")
    if not np.all(np.isfinite(X)):
        raise SvmError("X contains NaN or inf (2-D data trained with a 3-D feature variant?)")
    if len(np.unique(y)) < 2:
        raise SvmError(f"y: need at least 2 classes to fit, got {sorted(set(y.tolist()))}")
    if not C > 0:
        raise SvmError(f"C: expected > 0, got {C!r}")
    pipe = Pipeline(
        [
            ("scaler", StandardScaler()),
            ("svc", SVC(kernel="rbf", C=float(C), gamma=parse_gamma(gamma), decision_function_shape="ovr")),
        ]
    )
    pipe.fit(X, y)
    return pipe


@dataclass(frozen=True)
class SvmParams:
    """The fitted parameters, libsvm sign convention (what the artifact stores)."""

    scaler_mean: np.ndarray  # (d,)
    scaler_scale: np.ndarray  # (d,)
    support_vectors: np.ndarray  # (n_sv, d), in standardised space
    dual_coef: np.ndarray  # (k-1, n_sv)
    intercept: np.ndarray  # (k(k-1)/2,), = -rho
    gamma: float
    classes: np.ndarray  # (k,) str
    n_support: np.ndarray  # (k,) int

    def as_arrays(self) -> dict[str, np.ndarray]:
        return {
            "scaler_mean": self.scaler_mean,
            "scaler_scale": self.scaler_scale,
            "support_vectors": self.support_vectors,
            "dual_coef": self.dual_coef,
            "intercept": self.intercept,
            "gamma": np.array(self.gamma, dtype=np.float64),
            "classes": np.asarray(self.classes).astype(str),
            "n_support": self.n_support.astype(np.int64),
        }


class SvmModel:
    """Numpy RBF-SVM predictor built from :class:`SvmParams`."""

    def __init__(self, params: SvmParams) -> None:
        p = params
        mean = np.ascontiguousarray(p.scaler_mean, dtype=np.float64)
        scale = np.ascontiguousarray(p.scaler_scale, dtype=np.float64)
        sv = np.ascontiguousarray(p.support_vectors, dtype=np.float64)
        coef = np.asarray(p.dual_coef, dtype=np.float64)
        icpt = np.asarray(p.intercept, dtype=np.float64).reshape(-1)
        classes = np.asarray(p.classes).astype(str)
        n_sup = np.asarray(p.n_support, dtype=np.int64).reshape(-1)
        k = classes.shape[0]
        d = mean.shape[0]
        n_sv = sv.shape[0] if sv.ndim == 2 else -1
        problems = []
        if k < 2:
            problems.append(f"classes: need >= 2, got {k}")
        if mean.shape != (d,) or scale.shape != (d,):
            problems.append(f"scaler_mean/scale: expected (d,), got {mean.shape}/{scale.shape}")
        if sv.ndim != 2 or sv.shape[1] != d:
            problems.append(f"support_vectors: expected (n_sv, {d}), got {sv.shape}")
        if n_sup.shape != (k,) or int(n_sup.sum()) != n_sv or np.any(n_sup < 0):
            problems.append(f"n_support: expected {k} counts summing to {n_sv}, got {n_sup.tolist()}")
        if coef.shape != (k - 1, n_sv):
            problems.append(f"dual_coef: expected ({k - 1}, {n_sv}), got {coef.shape}")
        if icpt.shape != (k * (k - 1) // 2,):
            problems.append(f"intercept: expected ({k * (k - 1) // 2},), got {icpt.shape}")
        if not (np.isfinite(p.gamma) and p.gamma > 0):
            problems.append(f"gamma: expected > 0, got {p.gamma!r}")
        if len(set(classes.tolist())) != k:
            problems.append(f"classes: duplicates in {classes.tolist()}")
        if problems:
            raise SvmError("inconsistent SVM parameters: " + "; ".join(problems))
        for name, arr in (("scaler_mean", mean), ("scaler_scale", scale), ("support_vectors", sv), ("dual_coef", coef), ("intercept", icpt)):
            if not np.all(np.isfinite(arr)):
                raise SvmError(f"inconsistent SVM parameters: {name} contains NaN or inf")
        if np.any(scale == 0):
            raise SvmError("inconsistent SVM parameters: scaler_scale contains 0")

        self.params = SvmParams(mean, scale, sv, coef, icpt, float(p.gamma), classes, n_sup)
        self.classes = classes
        self.n_features = d
        self.n_classes = k
        self._inv_scale = 1.0 / scale
        self._mean = mean
        self._sv = sv
        self._sv_sq = np.einsum("ij,ij->i", sv, sv)
        self._neg_gamma = -float(p.gamma)
        starts = np.concatenate([[0], np.cumsum(n_sup)])
        pairs = [(i, j) for i in range(k) for j in range(i + 1, k)]
        w = np.zeros((len(pairs), n_sv), dtype=np.float64)
        vote_i = np.zeros((len(pairs), k))
        vote_j = np.zeros((len(pairs), k))
        for pi, (i, j) in enumerate(pairs):
            si, ei, sj, ej = starts[i], starts[i + 1], starts[j], starts[j + 1]
            w[pi, si:ei] = coef[j - 1, si:ei]
            w[pi, sj:ej] = coef[i, sj:ej]
            vote_i[pi, i] = 1.0
            vote_j[pi, j] = 1.0
        self._w_t = np.ascontiguousarray(w.T)  # (n_sv, pairs)
        self._sv_class = np.repeat(np.arange(k), n_sup)  # (n_sv,) class index of each support vector
        self._icpt = icpt
        self._vote_i = vote_i
        self._vote_j = vote_j
        self._pairs = pairs

    # ----------------------------------------------------------------- construction
    @classmethod
    def from_pipeline(cls, pipe: Any) -> "SvmModel":
        """From a fitted :func:`train_svm` pipeline (or any StandardScaler→SVC(rbf) pipeline)."""
        try:
            scaler = pipe.named_steps["scaler"]
            svc = pipe.named_steps["svc"]
        except (AttributeError, KeyError):
            raise SvmError("expected a Pipeline with steps 'scaler' (StandardScaler) and 'svc' (SVC)") from None
        if getattr(svc, "kernel", None) != "rbf":
            raise SvmError(f"only the RBF kernel is supported, got {getattr(svc, 'kernel', None)!r}")
        classes = np.asarray(svc.classes_)
        coef = np.asarray(svc.dual_coef_, dtype=np.float64)
        icpt = np.asarray(svc.intercept_, dtype=np.float64)
        if classes.shape[0] == 2:
            # scikit-learn negates the public binary parameters relative to libsvm.
            coef, icpt = -coef, -icpt
        return cls(
            SvmParams(
                scaler_mean=np.asarray(scaler.mean_, dtype=np.float64),
                scaler_scale=np.asarray(scaler.scale_, dtype=np.float64),
                support_vectors=np.asarray(svc.support_vectors_, dtype=np.float64),
                dual_coef=coef,
                intercept=icpt,
                gamma=float(svc._gamma),
                classes=classes.astype(str),
                n_support=np.asarray(svc.n_support_, dtype=np.int64),
            )
        )

    # ----------------------------------------------------------------- prediction
    def _check_x(self, X: np.ndarray) -> np.ndarray:
        X = np.asarray(X, dtype=np.float64)
        if X.ndim == 1:
            X = X[None, :]
        if X.ndim != 2 or X.shape[1] != self.n_features:
            raise SvmError(f"X: expected (n, {self.n_features}) features, got shape {X.shape}")
        return X

    def _kernel(self, X: np.ndarray) -> np.ndarray:
        X = self._check_x(X)
        Z = (X - self._mean) * self._inv_scale
        d2 = self._sv_sq[None, :] - 2.0 * (Z @ self._sv.T) + np.einsum("ij,ij->i", Z, Z)[:, None]
        np.maximum(d2, 0.0, out=d2)
        return np.exp(self._neg_gamma * d2)

    def decision_ovo(self, X: np.ndarray) -> np.ndarray:
        """libsvm pairwise decision values, (n, k(k-1)/2), pair order (0,1), (0,2), ..."""
        return self._kernel(X) @ self._w_t + self._icpt

    def predict_with_kernel(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(labels, k_max): k_max = largest RBF kernel value to the winning class's support vectors."""
        K = self._kernel(X)
        win = np.argmax(self._votes(K @ self._w_t + self._icpt), axis=1)
        kmax = np.zeros(K.shape[0])
        for c in np.unique(win):
            rows = win == c
            kmax[rows] = K[np.ix_(rows, self._sv_class == c)].max(axis=1)
        return self.classes[win], kmax

    def _votes(self, dec: np.ndarray) -> np.ndarray:
        pos = (dec > 0).astype(np.float64)
        return pos @ self._vote_i + (1.0 - pos) @ self._vote_j

    def decision_ovr(self, X: np.ndarray) -> np.ndarray:
        """scikit-learn's ``decision_function`` (shape 'ovr'): votes + bounded confidence sums."""
        dec = self.decision_ovo(X)
        votes = self._votes(dec)
        conf = dec @ (self._vote_i - self._vote_j)
        return votes + conf / (3.0 * (np.abs(conf) + 1.0))

    def predict(self, X: np.ndarray) -> np.ndarray:
        dec = self.decision_ovo(X)
        # argmax takes the first maximum: libsvm's tie rule (lowest class index).
        return self.classes[np.argmax(self._votes(dec), axis=1)]

    def predict_one(self, x: np.ndarray) -> tuple[str, float]:
        """(label, vote share in [1/(k-1)·⌈…⌉, 1]) for one feature vector."""
        dec = self.decision_ovo(x)
        votes = self._votes(dec)[0]
        win = int(np.argmax(votes))
        return str(self.classes[win]), float(votes[win] / (self.n_classes - 1))

    def predict_one_margin(self, x: np.ndarray) -> tuple[str, float, float]:
        """(label, vote share, ovr margin over the runner-up)."""
        label, share, margin, _ = self.predict_one_full(x)
        return label, share, margin

    def predict_one_full(self, x: np.ndarray) -> tuple[str, float, float, float]:
        """(label, vote share, ovr margin over the runner-up, k_max to the winner's support vectors)."""
        K = self._kernel(x)
        dec = K @ self._w_t + self._icpt
        votes = self._votes(dec)[0]
        win = int(np.argmax(votes))
        conf = dec[0] @ (self._vote_i - self._vote_j)
        ovr = votes + conf / (3.0 * (np.abs(conf) + 1.0))
        others = np.delete(ovr, win)
        kmax = float(K[0, self._sv_class == win].max())
        return str(self.classes[win]), float(votes[win] / (self.n_classes - 1)), float(ovr[win] - others.max()), kmax


class SvmClassifier:
    """The SVM behind the same ``update(reading, t_s=...)`` interface as the rule.

    Stateless per reading (the paper's classifier receives f_t unsmoothed); ``"none"``
    without a hand.  ``image_wh_px`` is needed only for the ``kinivi2d`` variant: a
    reading's own frame size (``HandReading.image_wh_px``, set by the hand detector)
    wins; ``image_wh_px`` is the fallback for readings without one (the Tello's 960 x 720).
    ``reject_min_kernel`` is the open-set reject (module docstring); 0 disables it.
    ``pattern_gate`` maps a motion class to the finger patterns (ints, :func:`finger_pattern`)
    its training rows showed; ``None`` = the gate is off.  A gated class missing from it
    allows no pattern (fail closed: it was never seen in training).
    """

    def __init__(
        self,
        model: SvmModel,
        *,
        feature_variant: str,
        mirror_left: bool = False,
        image_wh_px: tuple[int, int] = (960, 720),
        reject_min_kernel: float = 0.0,
        pattern_gate: "dict[str, Sequence[int]] | None" = None,
        pattern_extended_max_deg: float = DEFAULT_EXTENDED_MAX_DEG,
    ) -> None:
        from igate.gesture.features import FEATURE_DIMS  # noqa: PLC0415

        if not (np.isfinite(reject_min_kernel) and 0.0 <= reject_min_kernel < 1.0):
            raise SvmError(f"reject_min_kernel: expected 0 <= k < 1, got {reject_min_kernel!r}")

        dim = FEATURE_DIMS.get(feature_variant)
        if dim is None:
            raise SvmError(f"unknown feature variant {feature_variant!r}")
        if dim != model.n_features:
            raise SvmError(
                f"feature variant {feature_variant!r} has {dim} features but the model expects {model.n_features}"
            )
        self.model = model
        self.feature_variant = feature_variant
        self.mirror_left = bool(mirror_left)
        self.image_wh_px = image_wh_px
        self.reject_min_kernel = float(reject_min_kernel)
        self.pattern_gate = None if pattern_gate is None else {str(c): frozenset(int(p) for p in v)
                                                               for c, v in pattern_gate.items()}
        self.pattern_extended_max_deg = float(pattern_extended_max_deg)
        # Per gated class: a bit mask over the 16 patterns.
        self._allowed: dict[str, int] | None = None
        if self.pattern_gate is not None:
            check_extended_max_deg(self.pattern_extended_max_deg)
            bad = [p for v in self.pattern_gate.values() for p in v if not 0 <= p < _N_PATTERNS]
            if bad:
                raise SvmError(f"pattern_gate: patterns must be 0..{_N_PATTERNS - 1}, got {bad[:3]}")
            self._allowed = {str(c): sum(1 << p for p in self.pattern_gate.get(str(c), ()))
                             for c in model.classes if str(c) in PATTERN_GATED}

    @classmethod
    def from_artifact(
        cls,
        path: str,
        *,
        expected_sha256: str | None = None,
        expected_variant: str | None = None,
        image_wh_px: tuple[int, int] = (960, 720),
    ) -> "SvmClassifier":
        from igate.gesture.artifact import load_artifact  # noqa: PLC0415

        model, meta = load_artifact(path, expected_sha256=expected_sha256, expected_variant=expected_variant)
        reject = meta.get("reject") or {}
        gate, ext = pattern_gate_of(meta, name=path)
        return cls(model, feature_variant=meta["feature_variant"], mirror_left=bool(meta.get("mirror_left", False)),
                   image_wh_px=image_wh_px, reject_min_kernel=float(reject.get("min_kernel", 0.0)),
                   pattern_gate=gate, pattern_extended_max_deg=ext)

    def reset(self) -> None:  # stateless
        return None

    def update(self, reading: HandReading | None, *, t_s: float) -> GesturePrediction:
        if reading is None:
            return GesturePrediction(label=NONE, confidence=0.0, t_s=t_s, source="svm")
        try:
            wh = reading.image_wh_px if reading.image_wh_px is not None else self.image_wh_px
            x = features_for(self.feature_variant, reading.landmarks_norm, reading.handedness, self.mirror_left, image_wh_px=wh)
        except FeatureError as e:
            raise SvmError(f"reading (seq {reading.seq}): {e}") from None
        label, share, margin, kmax = self.model.predict_one_full(x)
        reason = None
        if label == OTHER:
            reason = "svm_class_other"
        elif kmax < self.reject_min_kernel:
            label, reason = OTHER, "svm_reject_far"
        elif self._allowed is not None and label in self._allowed:
            pat = finger_pattern(reading.landmarks_norm, image_wh_px=wh, extended_max_deg=self.pattern_extended_max_deg)
            if not self._allowed[label] >> pat & 1:
                label, reason = OTHER, "svm_reject_pattern"
        if label == OTHER:
            share = 0.0
        return GesturePrediction(label=label, confidence=share, t_s=t_s, source="svm", seq=reading.seq, margin=margin,
                                 reason=reason, kernel_max=kmax)


def pattern_gate_of(meta: dict[str, Any], *, name: str = "artifact") -> tuple[dict[str, list[int]] | None, float]:
    """(allowed patterns per class, extended_max_deg) from an artifact's metadata; (None, 90) when
    it has no ``pattern_gate`` (an artifact from before session 7, or trained with the gate off)."""
    g = meta.get("pattern_gate")
    if not g:
        return None, DEFAULT_EXTENDED_MAX_DEG
    try:
        patterns = {str(c): [parse_pattern(p) for p in v] for c, v in dict(g["patterns"]).items()}
        ext = float(g["extended_max_deg"])
    except (KeyError, TypeError, ValueError) as e:
        from igate.gesture.artifact import ArtifactError  # noqa: PLC0415 - artifact imports this module

        raise ArtifactError(f"SVM artifact {name!r}: malformed pattern_gate metadata ({e})") from None
    return patterns, ext
