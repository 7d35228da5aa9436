"""A hand-written run directory with known face-verification answers (test code only)."""

from __future__ import annotations

from pathlib import Path

from igate.config import Config
from igate.runlog import RunWriter
from igate.runlog.manifest import build_manifest

# applied scores (one frame after the detection frame i % 4 == 1); frames 9 and 13 find no face
SCORES = {2: 0.97, 6: 0.96, 18: 0.94, 22: 0.92, 26: 0.91, 30: 0.90, 34: 0.97, 38: 0.96}
# the Schmitt trigger (0.95 / 0.93, k = 3) over SCORES: closes at 30 (third score < 0.93), reopens at 34
GATE_OPEN = [(2, 30), (34, 40)]
FLIPPED = 26  # logged closed although the replay holds it open (as a stale crop would)


def _authorized(i: int) -> bool:
    if i == FLIPPED:
        return False
    return any(a <= i < b for a, b in GATE_OPEN)


def write_run(runs_dir: Path, *, scores=SCORES, trials=True, manifest=None) -> Path:
    w = RunWriter.create(runs_dir)
    w.write_manifest(manifest if manifest is not None else build_manifest(config=Config().to_dict(), command_line=["t"]))
    for i in range(40):
        row = {"seq": i + 1, "consumed_index": i, "t_rx": 0.1 * i, "t_consume": 0.1 * i + 0.01, "authorized": _authorized(i),
               "faces_ran": i % 4 == 1, "hands_ran": i % 2 == 0}
        if i % 4 == 1:
            row["n_faces"] = 0 if i in (9, 13) else 1
            if row["n_faces"]:
                row["face_area_frac"] = 0.0625 if i < 20 else 0.015625  # sqrt(rho) d = 0.25 m at 1 m and 2 m
        if i in scores:
            row["similarity"] = scores[i]
            row["detection_age_ms"] = 110.0
        w.write("frames", row)
    if trials:
        w.write("trials", {"trial_id": "t1", "kind": "ground", "cue": "1.0m", "t_start": 0.0, "t_end": 1.95})
        w.write("trials", {"trial_id": "t2", "kind": "ground", "cue": "d=200cm", "t_start": 2.0, "t_end": 3.95})
        w.write("trials", {"trial_id": "t3", "kind": "cued_hold", "cue": "LEFT", "t_start": 0.0, "t_end": 3.95})
    w.write_summary({"ok": True})
    w.close()
    return w.path
