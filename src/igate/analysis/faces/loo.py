"""Leave-one-out over a folder of identity folders (``igate eval faces --leave-one-out DIR``).

``DIR/<identity>/*.jpg``: every image of every identity is, in turn, the one genuine probe; the
identity's *other* images (up to ``identity.enrol_n`` acceptable ones) are enrolled into a
template; every image of every *other* identity is an impostor probe against that template.
Images are embedded once (the cache applies) and all comparisons pooled into one
:class:`~igate.analysis.faces.evaluate.FaceEvalReport`, so FMR/FNMR carry Wilson intervals and
a genuine probe with no detectable face counts as a failure to acquire (ISO/IEC 19795-1 reports
FTA beside FNMR) instead of ending the run. A held-out image is never in its own template (no
self-matches), and a copy of the same image under another name is caught by content hash.

Identities with a single image cannot give a genuine comparison (their image still serves as
an impostor probe for everyone else); identities whose other images hold no acceptable face
give no template; both are counted and named in the report.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from igate.analysis.faces.evaluate import (
    EvaluationError, FaceEvalReport, Item, embedder_id_of, image_key, acceptable_for_enrolment, collect_items,
    embed_items, evaluate_scores, probe_score, template_of, config_of,
)
from igate.config import Config


def leave_one_out(root: str | Path, *, cfg: Config | None = None, cache_dir: str | Path | None = None,
                  workers: int | None = None, progress: bool = True) -> FaceEvalReport:
    import os

    from igate.identity.embedder import EmbedderSpec

    ident = config_of(cfg, "leave_one_out").identity
    root = Path(root)
    if not root.is_dir():
        raise EvaluationError(f"--leave-one-out {str(root)!r}: expected a folder of identity folders")
    folders = sorted(d for d in root.iterdir() if d.is_dir())
    ids = {d.name: collect_items(d) for d in folders}
    ids = {k: v for k, v in ids.items() if v}
    if len(ids) < 2:
        raise EvaluationError(f"--leave-one-out {str(root)!r}: found {len(ids)} identity folder(s) with images; "
                              "need at least 2 (one folder of photos per person)")
    spec = EmbedderSpec.from_config(ident)
    eid = embedder_id_of(spec)
    tau_on, tau_off = ident.thresholds()
    order = [(name, it) for name, items in ids.items() for it in items]
    n_workers = workers if workers is not None else max(1, min(2, os.cpu_count() or 1))
    probes, counters = embed_items([it for _, it in order], spec, cache_dir=cache_dir,
                                   max_faces=ident.max_faces_embedded, workers=n_workers, progress=progress)
    hashes: dict[str, str] = {}
    keys = [image_key(it, hashes) for _, it in order]
    rules = dict(min_face_px=ident.enrol_min_face_px, min_score=ident.enrol_min_score,
                 min_sharpness=ident.enrol_min_sharpness)
    ok = [acceptable_for_enrolment(p, **rules) for p in probes]
    g_items: list[Item] = []
    g_scores: list[float | None] = []
    i_items: list[Item] = []
    i_scores: list[float | None] = []
    per_identity: dict[str, dict[str, Any]] = {}
    for name in ids:
        idx = [i for i, (n, _) in enumerate(order) if n == name]
        others = [i for i, (n, _) in enumerate(order) if n != name]
        row = {"images": len(idx), "templates": 0, "genuine_accepted": 0, "genuine_fta": 0, "no_template": []}
        per_identity[name] = row
        if len(idx) < 2:
            continue
        for held in idx:
            enrol = [i for i in idx if i != held and keys[i] != keys[held] and ok[i]][: ident.enrol_n]
            if not enrol:
                row["no_template"].append(order[held][1].label)
                continue
            tpl = template_of(probes, enrol, eid)
            row["templates"] += 1
            s = probe_score(probes[held], tpl)
            g_items.append(order[held][1])
            g_scores.append(s)
            if s is None:
                row["genuine_fta"] += 1
            elif s >= tau_on:
                row["genuine_accepted"] += 1
            for j in others:
                i_items.append(order[j][1])
                i_scores.append(probe_score(probes[j], tpl))
    if not g_items:
        raise EvaluationError(f"--leave-one-out {str(root)!r}: no identity has two images with an acceptable face")
    if all(s is None for s in g_scores):
        raise EvaluationError(f"--leave-one-out {str(root)!r}: every one of the {len(g_scores)} genuine probes "
                              "failed acquisition (no face found): FTA 100%, nothing to score")
    report = evaluate_scores(g_items, g_scores, i_items, i_scores, tau_on=tau_on, tau_off=tau_off, k=ident.k,
                             absence_close_s=ident.gate_absence_close_s, embedder_id=eid,
                             n_enrol=ident.enrol_n, cache_counts=counters)
    report.leave_one_out = {"root": str(root), "identities": per_identity}
    return report
