"""The report's figures, as PNG bytes (matplotlib, Agg backend: no display needed).

Each function takes a :class:`~igate.analysis.metrics.RunView` and returns PNG
bytes or None when the run has nothing to plot.  The report embeds them (HTML,
base64) or writes them next to the Markdown.
"""

from __future__ import annotations

import io
from typing import Sequence

import matplotlib

matplotlib.use("Agg")  # headless: the report runs on CI and over SSH

import matplotlib.pyplot as plt  # noqa: E402

from igate.analysis.metrics import MODES, RunView  # noqa: E402

DPI = 80  # ~600 px wide figures: legible, and a 5-figure HTML report stays well under 1 MB
MODE_ORDER = list(reversed(MODES))  # failsafe on top


def _png(fig: "plt.Figure") -> bytes:
    buf = io.BytesIO()
    fig.tight_layout()
    fig.savefig(buf, format="png", dpi=DPI)
    plt.close(fig)
    return buf.getvalue()


T_LABEL = "t (s since the run's first record)"


def run_t0(view: RunView) -> float:
    """The origin of every time axis: the earliest timestamp among the run's decisions,
    frames and telemetry (raw monotonic seconds are meaningless to a reader)."""
    cands = [r["t"] for r in view.decisions[:1] if r.get("t") is not None]
    cands += [f["t_rx"] for f in view.frames[:1] if f.get("t_rx") is not None]
    cands += [r["t_rx"] for r in view.telemetry[:1] if r.get("t_rx") is not None]
    return float(min(cands)) if cands else 0.0


def mode_timeline(view: RunView) -> bytes | None:
    d = view.decisions
    if not d:
        return None
    fig, ax = plt.subplots(figsize=(8, 2.6))
    ys = [MODE_ORDER.index(r["mode"]) if r.get("mode") in MODE_ORDER else -1 for r in d]
    t0 = run_t0(view)
    ax.step([r["t"] - t0 for r in d], ys, where="post", color="tab:blue")
    ax.set_yticks(range(len(MODE_ORDER)), MODE_ORDER)
    ax.set_xlabel(T_LABEL)
    ax.set_title(f"{view.name}: mode")
    ax.grid(alpha=0.3)
    return _png(fig)


def identity(view: RunView, *, tau_on: float | None, tau_off: float | None) -> bytes | None:
    fr = [f for f in view.frames if f.get("t_rx") is not None]
    if not fr:
        return None
    fig, ax = plt.subplots(figsize=(8, 2.8))
    t0 = run_t0(view)
    sim = [(f["t_rx"] - t0, f["similarity"]) for f in fr if f.get("similarity") is not None]
    if sim:
        ax.plot([s[0] for s in sim], [s[1] for s in sim], "o", ms=3, label="similarity S_t")
    ax.step([f["t_rx"] - t0 for f in fr], [1.0 if f.get("authorized") else 0.0 for f in fr], where="post",
            color="tab:green", alpha=0.7, label="authorized a_t")
    for tau, style in ((tau_on, "--"), (tau_off, ":")):
        if tau is not None:
            ax.axhline(tau, ls=style, color="grey", lw=1)
    ax.set_xlabel(T_LABEL)
    ax.set_title(f"{view.name}: similarity and authorization")
    ax.legend(loc="lower right", fontsize=8)
    ax.grid(alpha=0.3)
    return _png(fig)


def rc(view: RunView) -> bytes | None:
    d = view.decisions
    if not d:
        return None
    fig, ax = plt.subplots(figsize=(8, 2.8))
    t0 = run_t0(view)
    t = [r["t"] - t0 for r in d]
    for col, label in (("cmd_lr", "lr"), ("cmd_fb", "fb"), ("cmd_ud", "ud"), ("cmd_yaw", "yaw")):
        ax.step(t, [r.get(col) or 0 for r in d], where="post", label=label)
    ax.set_ylim(-105, 105)
    ax.set_xlabel(T_LABEL)
    ax.set_ylabel("rc")
    ax.set_title(f"{view.name}: RC setpoints (decisions)")
    ax.legend(loc="upper right", fontsize=8, ncol=4)
    ax.grid(alpha=0.3)
    return _png(fig)


def battery(view: RunView, *, failsafe_times: Sequence[float]) -> bytes | None:
    tel = [r for r in view.telemetry if r.get("battery_pct") is not None]
    if not tel:
        return None
    fig, ax = plt.subplots(figsize=(8, 2.8))
    t0 = run_t0(view)
    ax.plot([r["t_rx"] - t0 for r in tel], [r["battery_pct"] for r in tel], color="tab:orange", label="battery %")
    ax2 = ax.twinx()
    ax2.plot([r["t_rx"] - t0 for r in tel], [r.get("height_cm") or 0 for r in tel], color="tab:grey", alpha=0.6,
             label="height cm")
    ax2.set_ylabel("height (cm)")
    for iv in view.airborne:
        ax.axvspan(iv.start - t0, iv.end - t0, color="tab:blue", alpha=0.08)
    for tf in failsafe_times:
        ax.axvline(tf - t0, color="red", lw=1)
    ax.set_xlabel(T_LABEL)
    ax.set_ylabel("battery (%)")
    ax.set_title(f"{view.name}: battery, height, airborne (shaded), failsafe (red)")
    ax.grid(alpha=0.3)
    return _png(fig)


def latency(view: RunView) -> bytes | None:
    series = {
        "camera_to_command_ms": [r["camera_to_command_ms"] for r in view.decisions
                                 if r.get("camera_to_command_ms") is not None],
        "frame_age_ms": [f["frame_age_ms"] for f in view.frames if f.get("frame_age_ms") is not None],
        "transmit_wait_ms": [c["transmit_wait_ms"] for c in view.rows("commands")
                             if c.get("channel") == "rc" and c.get("transmit_wait_ms") is not None],
    }
    series = {k: v for k, v in series.items() if v}
    if not series:
        return None
    fig, ax = plt.subplots(figsize=(8, 2.8))
    ax.boxplot(list(series.values()), orientation="horizontal", whis=(5, 95), showfliers=True)
    ax.set_yticks(range(1, len(series) + 1), list(series))
    ax.set_xlabel("ms (whiskers: p5-p95)")
    ax.set_title(f"{view.name}: latency")
    ax.grid(alpha=0.3)
    return _png(fig)


def fps_vs_battery(points: Sequence[tuple[str, float, float]]) -> bytes | None:
    if not points:
        return None
    fig, ax = plt.subplots(figsize=(5, 3.5))
    names = sorted({p[0] for p in points})
    for n in names:
        ax.plot([p[2] for p in points if p[0] == n], [p[1] for p in points if p[0] == n], "o", ms=4, label=n)
    ax.set_xlabel("battery (%)")
    ax.set_ylabel("stream fps")
    ax.set_title("fps vs battery (windows, all runs)")
    if len(names) <= 10:
        ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    return _png(fig)
