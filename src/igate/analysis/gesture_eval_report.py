"""Write a gesture-evaluation result as JSON, Markdown (the paper's layout) and PNGs.

Files in ``out_dir``:
  ``gesture_eval.json``           the full result (NaN written as null)
  ``gesture_eval.md``             tables: three protocols, per-session, transfer matrix,
                                  factor groups, and Table III for each cued-hold capture
  ``transfer_<variant>.png``      train (rows) x test (columns) accuracy
  ``loso_confusion_<variant>.png``  summed leave-one-session-out confusion
  ``holds_confusion_<name>.png``  cue x prediction (incl. none) of a cued capture
Plots use matplotlib's Agg backend (no display needed).
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from igate.errors import UserError


class ReportError(UserError, OSError):
    """The output directory cannot be written."""


def _clean(obj: Any) -> Any:
    if isinstance(obj, Mapping):
        return {str(k): _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _clean(obj.tolist())
    if isinstance(obj, (np.bool_, bool)):
        return bool(obj)
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        return None if math.isnan(float(obj)) else float(obj)
    return obj


def to_json(result: Mapping[str, Any]) -> str:
    return json.dumps(_clean(result), indent=2, allow_nan=False)


def _f3(x: Any) -> str:
    return "–" if x is None else f"{x:.3f}"


def _ci(acc: float, ci: list[float]) -> str:
    return f"{acc:.3f} [{ci[0]:.3f}, {ci[1]:.3f}]"


def markdown(result: Mapping[str, Any]) -> str:
    """The result as Markdown tables (numbers to 3 decimals, as in the paper)."""
    lines: list[str] = ["# Gesture evaluation", ""]
    by_variant = result.get("by_variant") or {}
    if by_variant:
        lines += ["## Three protocols (per-frame accuracy)", "",
                  "| Features | Within session | Held-out session (LOSO mean) | Transfer (pair mean) | r(overlap, transfer) |",
                  "|---|---:|---:|---:|---:|"]
        for v, s in result["summary"].items():
            lines.append(f"| {v} | {_f3(s['within_session_mean'])} | {_f3(s['loso_mean'])} | "
                         f"{_f3(s['transfer_mean'])} | {_f3(s['r_overlap_transfer'])} |")
        lines.append("")
        sess = result["sessions"]
        lines += ["## Sessions", "", "| Session | Frames | Background | Illumination | Palm p5 / p50 / p95 |",
                  "|---|---:|---|---|---|"]
        for s in sess:
            p = s["palm_length_p5_p50_p95"]
            palm = "–" if p is None else f"{p[0]:.3f} / {p[1]:.3f} / {p[2]:.3f}"
            lines.append(f"| {s['name']} | {s['n']} | {s['background'] or '–'} | {s['illumination'] or '–'} | {palm} |")
        lines.append("")
        for v, r in by_variant.items():
            names = [s["name"] for s in sess]
            lines += [f"## Features: {v}", ""]
            dens = r["sampling_density"]
            pcs = [d["per_class"] for d in next(iter(dens.values()))]
            head = "| Session | Within-session split | " + " | ".join(f"{n}/class" for n in pcs)
            head += " | LOSO (held out) |" if "loso" in r else " |"
            lines += [head, "|---|---:|" + "---:|" * len(pcs) + ("---:|" if "loso" in r else "")]
            for n in names:
                # A class short of n frames keeps all it has: show how many were retained.
                row = f"| {n} | {r['within_session'][n]['accuracy']:.3f} | " + " | ".join(
                    f"{d['accuracy']:.4f}" + (f" (≥{d['n_retained_min']})" if d["n_retained_min"] < d["per_class"] else "")
                    for d in dens[n])
                row += f" | {r['loso']['per_session'][n]:.3f} |" if "loso" in r else " |"
                lines.append(row)
            if "loso" in r:
                lines.append(f"| mean | {r['within_session_mean']:.3f} |" + " |" * len(pcs)
                             + f" {r['loso']['mean']:.3f} |")
            lines.append("")
            if "transfer" in r:
                t = r["transfer"]
                lines += ["Transfer (rows: trained on, columns: tested on)", "",
                          "| train \\ test | " + " | ".join(t["sessions"]) + " |",
                          "|---|" + "---:|" * len(t["sessions"])]
                for name, row in zip(t["sessions"], t["matrix"]):
                    lines.append(f"| {name} | " + " | ".join("·" if x is None else f"{x:.3f}" for x in row) + " |")
                lines.append("")
                f = r["factors"]
                lines += ["| What changes | Pairs | Mean | Range |", "|---|---:|---:|---|"]
                for g, d in f["groups"].items():
                    rng = "–" if d["n"] == 0 else f"{d['min']:.3f}–{d['max']:.3f}"
                    lines.append(f"| {g} | {d['n']} | {_f3(d['mean'])} | {rng} |")
                te = f["test"]
                if te["p"] is not None:
                    lines.append("")
                    lines.append(f"Background alone vs illumination alone: exact permutation p = {te['p']:.3f} "
                                 f"(smallest attainable at these group sizes: {te['min_attainable_p']:.3f}).")
                c = f["pearson_r_with_transfer"]
                lines.append(f"Pearson r with transfer: hand-scale overlap {_f3(c['hand_scale_overlap'])}, "
                             f"shared background {_f3(c['shared_background'])}, "
                             f"shared illumination {_f3(c['shared_illumination'])} (n = {len(t['pairs'])} pairs).")
                lines.append("")
    for name, h in (result.get("cued_holds") or {}).items():
        lines += [f"## Cued holds: {name}", "",
                  "Recall is unconditioned; the bracketed figure conditions on detection. "
                  "Per hold scores each hold by majority vote.", "",
                  "| Class | Recall | Prec. | F1 |", "|---|---:|---:|---:|"]
        for c, d in h["per_class"].items():
            if d["n_frames"] == 0:
                continue
            rec = _f3(d["recall"])
            if d["recall_given_detection"] is not None and abs(d["recall_given_detection"] - d["recall"]) >= 5e-4:
                rec += f" ({d['recall_given_detection']:.3f})"
            lines.append(f"| {c} | {rec} | {_f3(d['precision'])} | {_f3(d['f1'])} |")
        pf, ph = h["per_frame"], h["per_hold"]
        lines += [f"| Per frame | {_ci(pf['accuracy'], pf['wilson'])} | hold bootstrap [{pf['hold_bootstrap'][0]:.3f}, "
                  f"{pf['hold_bootstrap'][1]:.3f}] | n = {pf['n']} |",
                  f"| Per hold | {_ci(ph['accuracy'], ph['wilson'])} | | n = {ph['n']} |",
                  f"| Detection | {h['detection_rate']:.3f} | | |", ""]
        cells = h.get("extension_by_cue_prediction")
        if cells:
            digits = list(cells[0]["extension"])
            lines += ["Digit extension / palm length by (cue, prediction) (vocabulary packing)", "",
                      "| Cue | Read as | Frames | " + " | ".join(digits) + " |",
                      "|---|---|---:|" + "---:|" * len(digits)]
            for c in cells:
                lines.append(f"| {c['cue']} | {c['prediction']} | {c['n']} | "
                             + " | ".join(f"{c['extension'][d]:.3f}" for d in digits) + " |")
            lines.append("")
    lines += _intent_markdown(result)
    gap = result.get("cued_hold_gap")
    if gap:
        lines += [f"## Accuracy gap {gap['a']} − {gap['b']}: {gap['gap']:.3f}", "",
                  "| Class | Contribution | Share |", "|---|---:|---:|"]
        for c, d in gap["per_class"].items():
            share = "–" if d["share"] is None else f"{100 * d['share']:.0f}%"
            lines.append(f"| {c} | {d['contribution']:+.3f} | {share} |")
        lines.append("")
    return "\n".join(lines)


def _confusion_md(labels: list[str], m: list[list[int]], *, cols: list[str] | None = None) -> list[str]:
    cols = cols or labels
    out = ["| true \\ read as | " + " | ".join(cols) + " |", "|---|" + "---:|" * len(cols)]
    for lab, row in zip(labels, m):
        out.append(f"| {lab} | " + " | ".join(str(int(x)) for x in row) + " |")
    return out + [""]


def _intent_markdown(result: Mapping[str, Any]) -> list[str]:
    """Issue 17: macro-F1 and confusion for every protocol, and the false-command rate."""
    lines: list[str] = []
    by_variant = result.get("by_variant") or {}
    if by_variant:
        lines += ["## Macro-F1 and confusion (every protocol)", ""]
        if result.get("blocks"):
            b = result["blocks"]
            lines += [f"Protocol 2 runs on {b['k']} contiguous per-class blocks of {b['parent']} "
                      "(a blocked leave-one-session-out).", ""]
        lines += ["| Features | Within-session macro-F1 (mean) | LOSO macro-F1 |", "|---|---:|---:|"]
        for v, sm in result.get("summary", {}).items():
            lines.append(f"| {v} | {_f3(sm.get('within_session_macro_f1_mean'))} | {_f3(sm.get('loso_macro_f1'))} |")
        lines.append("")
        for v, r in by_variant.items():
            if "loso" in r:
                lines += [f"LOSO confusion, {v} (summed over folds)", ""]
                lines += _confusion_md(r["loso"]["labels"], r["loso"]["confusion"])
    for name, h in (result.get("cued_holds") or {}).items():
        if h.get("macro_f1") is not None or h.get("false_command_rate") is not None:
            lines += [f"Cued holds {name}: macro-F1 {_f3(h.get('macro_f1'))}; false-command rate on OTHER-cued hand "
                      f"frames {_f3(h.get('false_command_rate'))} (n = {h.get('n_other_hand_frames', 0)})", ""]
            c = h["confusion"]
            lines += _confusion_md(c["rows"], c["matrix"], cols=c["cols"])
    intent = result.get("intent")
    if intent:
        t = intent["targets"]
        lines += ["## Command intent: false-command rate beside acceptance", "",
                  f"Targets: false-command rate <= {t['false_command_rate_max']:.0%} of non-vocabulary hand frames, "
                  f"acceptance >= {t['acceptance_min']:.0%}, <= {t['us_per_reading_max']:.0f} us per reading. "
                  f"Non-vocabulary data: {', '.join(intent['nonvocab_sessions'])} (disjoint from what the rule's "
                  "constants and the reject thresholds were chosen on).", "",
                  "| Classifier | False-command rate | Motion / hand frames | Acceptance | us/reading (median) |",
                  "|---|---:|---:|---:|---:|"]
        for name in ("rule", "svm"):
            r = intent.get(name)
            if not r:
                continue
            fc = r.get("false_command") or {}
            ac = r["acceptance"]
            if "rate" not in ac:  # rule: per session
                vals = [v for v in ac.values() if v.get("rate") is not None]
                rate = sum(v["rate"] * v["n"] for v in vals) / max(1, sum(v["n"] for v in vals)) if vals else None
            else:
                rate = ac["rate"]
            lines.append(f"| {name} | {_f3(fc.get('rate'))} [{_f3((fc.get('wilson95') or [None])[0])}, "
                         f"{_f3((fc.get('wilson95') or [None, None])[1])}] | {fc.get('motion_frames')} / "
                         f"{fc.get('n_frames')} | {_f3(rate)} | {_f3(r.get('us_per_reading_median'))} |")
        lines.append("")
        for name in ("rule", "svm"):
            r = intent.get(name)
            if not r:
                continue
            accs = r["acceptance"] if "rate" not in r["acceptance"] else {"held-out blocks": r["acceptance"]}
            for sname, a in accs.items():
                lines += [f"{name} acceptance per class ({sname})" + (f"; excluded: {a['excluded']}" if a.get("excluded") else "")
                          + (f"; depth channel {r['depth_channel'][sname]}" if sname in (r.get("depth_channel") or {}) else "")]
                if a.get("not_in_defined_set"):
                    lines += [f"Defined set: {r.get('defined_set')}; cued rows outside it: {a['not_in_defined_set']}"]
                lines += ["", "| Class | Accepted | Rows | Answers |", "|---|---:|---:|---|"]
                for c, d in a["per_class"].items():
                    lines.append(f"| {c} | {d['accepted']:.3f} | {d['n']} | {d['answers']} |")
                lines.append("")
                for key, what in (("acceptance_all_cued_rows", "every cued row"), ("acceptance_depth_on", "defined set, depth channel on")):
                    b = (r.get(key) or {}).get(sname)
                    if b:
                        per = ", ".join(f"{c} {d['accepted']:.3f} ({d['n']})" for c, d in b["per_class"].items())
                        lines += [f"{name} acceptance, {what}: {_f3(b['rate'])} of {b['n']} — {per}", ""]
            for sname, b in (r.get("lateral_from_rotated_rows") or {}).items():
                per = ", ".join(f"{c} {d['accepted']:.3f} ({d['n']})" for c, d in b["per_class"].items())
                lines += [f"{name} lateral acceptance ({sname}; {r.get('lateral_note')}): {_f3(b['rate'])} of {b['n']} — {per}", ""]
            if r.get("other_train_sessions"):
                lines += [f"SVM auxiliary OTHER training sessions (every fold): {', '.join(r['other_train_sessions'])}", ""]
            if r.get("protocol"):
                lines += [f"SVM protocol: {r['protocol']}; reject ({r.get('reject_mode', 'quantile')}, chosen inside each "
                          f"fold's training) k_max thresholds per fold "
                          f"{[round(x, 4) for x in r['reject_min_kernel_per_fold'] if x is not None]}, keep quantiles "
                          f"{[x for x in r.get('reject_keep_quantile_per_fold', []) if x is not None]}", ""]
            if r.get("pattern_gate_per_fold"):
                lines += ["SVM finger-pattern gate per fold (chosen inside each fold's training): "
                          + "; ".join(r["pattern_gate_per_fold"]), ""]
    return lines


def _matrix_png(path: Path, m: np.ndarray, rows: list[str], cols: list[str], *, title: str,
                xlabel: str, ylabel: str, fmt: str, vmax: float | None = None) -> None:
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(max(4.5, 1.5 + 0.75 * len(cols)), max(3.5, 1.2 + 0.6 * len(rows))), dpi=110)
    try:
        show = np.ma.masked_invalid(m.astype(float))
        im = ax.imshow(show, cmap="viridis", vmin=0.0, vmax=vmax)
        ax.set_xticks(range(len(cols)), cols, rotation=45, ha="right")
        ax.set_yticks(range(len(rows)), rows)
        ax.set_xlabel(xlabel)
        ax.set_ylabel(ylabel)
        ax.set_title(title)
        top = float(np.nanmax(m)) if np.isfinite(m).any() else 1.0
        for (i, j), v in np.ndenumerate(m):
            if np.isfinite(v):
                ax.text(j, i, format(v, fmt), ha="center", va="center", fontsize=7,
                        color="black" if v > 0.6 * (vmax or top) else "white")
        fig.colorbar(im, ax=ax, fraction=0.046)
        fig.tight_layout()
        fig.savefig(path)
    finally:
        plt.close(fig)


def write_all(result: Mapping[str, Any], out_dir: str | Path, *, plots: bool = True) -> list[Path]:
    """Write JSON, Markdown and (if ``plots``) PNGs; returns the paths written."""
    out = Path(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
        written = [out / "gesture_eval.json", out / "gesture_eval.md"]
        written[0].write_text(to_json(result) + "\n")
        written[1].write_text(markdown(result) + "\n")
        if plots:
            for v, r in (result.get("by_variant") or {}).items():
                if "transfer" in r:
                    t = r["transfer"]
                    m = np.array([[np.nan if x is None else x for x in row] for row in t["matrix"]], dtype=float)
                    p = out / f"transfer_{v}.png"
                    _matrix_png(p, m, t["sessions"], t["sessions"], title=f"Transfer accuracy ({v})",
                                xlabel="tested on", ylabel="trained on", fmt=".3f", vmax=1.0)
                    written.append(p)
                if "loso" in r:
                    lab = r["loso"]["labels"]
                    p = out / f"loso_confusion_{v}.png"
                    _matrix_png(p, np.array(r["loso"]["confusion"], dtype=float), lab, lab,
                                title=f"LOSO confusion ({v})", xlabel="predicted", ylabel="true", fmt=".0f")
                    written.append(p)
            for name, h in (result.get("cued_holds") or {}).items():
                c = h["confusion"]
                p = out / f"holds_confusion_{name}.png"
                _matrix_png(p, np.array(c["matrix"], dtype=float), c["rows"], c["cols"],
                            title=f"Cued holds: {name}", xlabel="predicted", ylabel="cued", fmt=".0f")
                written.append(p)
    except OSError as e:
        raise ReportError(f"cannot write the evaluation report into {str(out)!r}: {e.strerror or e}") from None
    return written
