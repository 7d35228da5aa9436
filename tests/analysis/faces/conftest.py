"""Offline face-evaluation fixtures: the rendered evaluation scenes, evaluated once."""

from __future__ import annotations

import pytest


SWEEP_MARKS_M = (0.5, 0.75, 1.0, 1.25, 1.5, 2.0, 2.5, 3.0, 5.0, 6.0)


@pytest.fixture(scope="session")
def rendered_eval(tmp_path_factory, shared_data):
    """The rendered fixtures of ``face_scenes`` (person-free room views with drawn-face
    posters; grace_hopper at SWEEP_MARKS_M through real H.264; an enrolment video),
    evaluated once with the real detector and dlib (~70 probes, ~12 s) into a cache that
    later tests (the CLI) reuse.  Returns a dict of paths and the FaceEvalReport."""
    from face_scenes import render_background, render_enrolment, render_sweep

    from igate.config import Config, IdentityConfig
    from igate.analysis.faces.evaluate import evaluate_faces

    root = tmp_path_factory.mktemp("rendered")
    paths = {
        "background": render_background(root / "background"),
        "sweep": render_sweep(root / "sweep", SWEEP_MARKS_M, frames_per_mark=4),
        "enrol": render_enrolment(root / "enrol.mp4"),
        "negatives": shared_data / "images" / "hagrid_sample" / "call",
        "cache": root / "cache",
    }
    cfg = Config(identity=IdentityConfig(enrol_n=5))
    # positives: two of the sweep's marks (embedded once although listed twice)
    paths["positives"] = [paths["sweep"] / "1m.mp4", paths["sweep"] / "1.5m.mp4"]
    rep = evaluate_faces(paths["positives"], paths["negatives"], enrol_source=paths["enrol"], cfg=cfg,
                         cache_dir=paths["cache"], workers=1, progress=False,
                         background=paths["background"], sweep=paths["sweep"])
    return {**paths, "report": rep, "cfg": cfg}
