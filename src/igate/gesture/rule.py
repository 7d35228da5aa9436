"""The geometric rule exactly as deployed (paper §III-A/B), with the Δt fix as an option.

Per hand reading, on landmarks ``f_t`` (21 x 3, image-normalised):

1. ``s_t = α·f_t + (1 − α)·s_{t−1}`` (α = 0.35); ``s`` starts at the first reading's
   ``f_t`` and is reset when the hand is lost (``update(None)``).
2. ``v = p8 − p5`` (index tip minus index MCP) on ``s_t``.
3. ``A_t`` = area of the (x, y) bounding box of ``s_t``; ``Δs_t = (A_t − A_{t−1}) / A_{t−1}``
   over consecutive readings (0 on the first reading after a reset).  As deployed Δs_t
   is **not** divided by Δt, so the same motion reads differently at different rates.
   With ``divide_by_dt`` it is rescaled to a reference interval,
   ``Δs_t · ref_dt_s / Δt``, so θ_scale keeps its meaning at the deployed 15 Hz hand rate.
4. ``FORWARD`` (growing) / ``BACK`` (shrinking) if ``|Δs_t| > θ_scale`` (0.18); else the
   dominant axis of ``v`` if its magnitude exceeds θ_dir (0.10): x < 0 ``LEFT``, x > 0
   ``RIGHT``, y < 0 ``UP``, y > 0 ``DOWN`` (image axes, un-mirrored camera, see
   ``labels``); else ``CENTER``.  ``"none"`` only without a hand.

Command intent (issue 17; not in the paper, whose rule read a direction from any hand):
steps 4's directions and depth classes are given **only while the hand holds the
pointing pose** (index extended, the other fingers flexed, judged from joint angles with
hysteresis: :mod:`igate.gesture.pose`) — a relaxed hand moving closer is not FORWARD.
An open palm reads ``CENTER`` (an explicit hover, notbowen's "Stop"); a pointing hand
whose finger is too short in the image (pointing at the camera) also reads ``CENTER``.
Every other hand reads ``OTHER`` (not a gesture; confidence 0, never motion).  The pose
is judged on each raw reading ``f_t`` (the EMA would blend two poses during a change);
the EMA and Δs keep running through OTHER readings so they stay continuous.  The
prediction's ``reason`` says why a hand read OTHER.

Confidence (the rule has no posterior): for an emitted direction or depth class,
``min(1, 0.5 · value / threshold)`` — 0.5 just past the threshold, 1 at twice it; for
``CENTER``, ``1 − 0.5 · max(|v|_dom / θ_dir, |Δs| / θ_scale)`` — 1 for a perfectly still
neutral hand, 0.5 at a threshold.
"""

from __future__ import annotations


import numpy as np

from igate.config import GestureConfig
from igate.gesture.labels import NONE, OTHER
from igate.gesture.pose import NO_POSE, PALM, POINTING, PoseHysteresis, PoseThresholds
from igate.gesture.prediction import GesturePrediction
from igate.perception.types import HandReading

INDEX_MCP = 5
INDEX_TIP = 8


class RuleError(ValueError):
    pass


class RuleClassifier:
    def __init__(
        self,
        *,
        alpha: float = 0.35,
        theta_dir: float = 0.10,
        theta_scale: float = 0.18,
        divide_by_dt: bool = False,
        ref_dt_s: float = 0.0667,
        intent: bool = True,
        pose: PoseHysteresis | None = None,
        default_image_wh_px: tuple[int, int] = (960, 720),
    ) -> None:
        if not 0.0 < alpha <= 1.0:
            raise RuleError(f"alpha: expected 0 < alpha <= 1, got {alpha!r}")
        if not theta_dir > 0 or not theta_scale > 0:
            raise RuleError(f"theta_dir/theta_scale: expected > 0, got {theta_dir!r}/{theta_scale!r}")
        if not ref_dt_s > 0:
            raise RuleError(f"ref_dt_s: expected > 0 s, got {ref_dt_s!r}")
        self.alpha = float(alpha)
        self.theta_dir = float(theta_dir)
        self.theta_scale = float(theta_scale)
        self.divide_by_dt = bool(divide_by_dt)
        self.ref_dt_s = float(ref_dt_s)
        self._s: np.ndarray | None = None
        self._area_prev: float | None = None
        self._t_prev: float | None = None
        # intent=False is the paper's rule exactly as deployed (any hand gives a direction):
        # kept to reproduce the paper's figures; never the default.
        self.intent = bool(intent)
        # One hand track's pose history (issue 16 keeps one classifier per track).
        self.pose = pose if pose is not None else PoseHysteresis()
        # Readings that do not carry their frame size (HandReading.image_wh_px None).
        self.default_image_wh_px = default_image_wh_px

    @classmethod
    def from_config(cls, cfg: GestureConfig) -> "RuleClassifier":
        """From a :class:`igate.config.GestureConfig`."""
        return cls(
            alpha=cfg.ema_alpha,
            theta_dir=cfg.theta_dir,
            theta_scale=cfg.theta_scale,
            divide_by_dt=cfg.scale_divide_by_dt,
            ref_dt_s=cfg.scale_ref_dt_s,
            intent=cfg.rule_intent,
            pose=PoseHysteresis(PoseThresholds.from_config(cfg)),
        )

    def reset(self) -> None:
        self._s = None
        self._area_prev = None
        self._t_prev = None
        self.pose.reset()

    @property
    def smoothed_landmarks(self) -> np.ndarray | None:
        return None if self._s is None else self._s.copy()

    def update(self, reading: HandReading | None, *, t_s: float) -> GesturePrediction:
        if reading is None:
            self.reset()
            return GesturePrediction(label=NONE, confidence=0.0, t_s=t_s, source="rule")
        f = np.asarray(reading.landmarks_norm, dtype=np.float64)
        if f.shape != (21, 3) or not np.all(np.isfinite(f[:, :2])):
            raise RuleError(f"reading (seq {reading.seq}): expected finite (21, 3) landmarks, got shape {f.shape}")
        self._s = f.copy() if self._s is None else self.alpha * f + (1.0 - self.alpha) * self._s
        s = self._s
        v = s[INDEX_TIP, :2] - s[INDEX_MCP, :2]
        xs, ys = s[:, 0], s[:, 1]
        area = float((xs.max() - xs.min()) * (ys.max() - ys.min()))

        delta_s = 0.0
        if self._area_prev is not None and self._area_prev > 0.0:
            delta_s = (area - self._area_prev) / self._area_prev
            if self.divide_by_dt and self._t_prev is not None:
                dt_s = t_s - self._t_prev
                # A repeated or backwards timestamp carries no rate information: keep as deployed.
                if dt_s > 0:
                    delta_s *= self.ref_dt_s / dt_s
        self._area_prev = area
        self._t_prev = t_s

        ax = int(np.argmax(np.abs(v)))  # 0 = x, 1 = y; ties go to x (lateral)
        v_dom = float(abs(v[ax]))
        wh = reading.image_wh_px if reading.image_wh_px is not None else self.default_image_wh_px
        pose = self.pose.update(f, image_wh_px=wh) if self.intent else POINTING
        reason = None
        if pose == PALM:
            label, conf = "CENTER", 1.0
        elif pose != POINTING:
            label, conf = OTHER, 0.0
            reason = "pose_entering" if self.pose.candidate != NO_POSE else "not_pointing"
        elif abs(delta_s) > self.theta_scale:
            label = "FORWARD" if delta_s > 0 else "BACK"
            conf = min(1.0, 0.5 * abs(delta_s) / self.theta_scale)
        elif v_dom > self.theta_dir:
            if ax == 0:
                label = "LEFT" if v[0] < 0 else "RIGHT"
            else:
                label = "UP" if v[1] < 0 else "DOWN"
            conf = min(1.0, 0.5 * v_dom / self.theta_dir)
        else:
            label = "CENTER"
            conf = 1.0 - 0.5 * max(v_dom / self.theta_dir, abs(delta_s) / self.theta_scale)
        return GesturePrediction(
            label=label,
            confidence=float(conf),
            t_s=t_s,
            source="rule",
            seq=reading.seq,
            v_norm=(float(v[0]), float(v[1])),
            delta_s=float(delta_s),
            box_area_norm=area,
            reason=reason,
        )
