"""`igate view RUN`: a run directory as a Rerun recording, read back with Rerun's own API."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

rerun_chunk = pytest.importorskip("rerun.chunk", reason="the viewer extra (rerun-sdk) is part of .[test]")

from igate.runlog import load_run  # noqa: E402
from igate.viewer.export import ViewError, export_run  # noqa: E402

GOLDEN = Path(__file__).resolve().parents[1] / "analysis" / "golden" / "rundirs" / "golden_rule"


def entity_rows(rrd: Path) -> dict[str, int]:
    """Rows per entity path (static rows excluded), from the .rrd as Rerun reads it."""
    counts: dict[str, int] = {}
    for ch in rerun_chunk.RrdReader(str(rrd)).store().stream():
        if ch.is_static:
            continue
        counts[ch.entity_path] = counts.get(ch.entity_path, 0) + ch.num_rows
    return counts


def test_golden_run_converts_with_every_table_row(tmp_path: Path) -> None:
    run = load_run(GOLDEN)
    res = export_run(GOLDEN, tmp_path / "g.rrd")
    rows = entity_rows(res.path)
    t = run.tables
    assert rows["/decision"] == len(t["decisions"]) == res.rows["decisions"] > 0
    assert rows["/rc/lr"] == sum(1 for d in t["decisions"] if d["cmd_lr"] is not None)
    n_rc = sum(1 for c in t["commands"] if c["channel"] == "rc")
    assert rows["/wire/lr"] == n_rc > 0
    assert rows["/telemetry/battery_pct"] == len(t["telemetry"]) > 0
    assert rows["/gate/similarity"] == sum(1 for f in t["frames"] if f["similarity"] is not None) > 0
    # the thresholds are drawn as lines beside every similarity sample, at the run's values
    assert rows["/gate/tau_on"] == rows["/gate/similarity"]
    # each trial is a span: one sample at its start and one at its end
    for tr in t["trials"]:
        assert rows[f"/trials/{tr['trial_id']}"] == 2
    assert res.video_samples == 0  # the golden run was not flown with --record-video
    # command provenance (schema 3): a binding line per hand frame with a hand track, and the
    # face tracks per face frame (the golden runs were migrated from schema 2: no tracks, none
    # logged; a flight with tracks is checked in test_fly_rerun_records_the_flight_live)
    hand_rows = [f for f in t["frames"] if f.get("hand_tracks")]
    assert rows.get("/binding", 0) == len(hand_rows) == rows.get("/binding/hands_operator", 0)
    assert rows.get("/identity/tracks", 0) == sum(1 for f in t["frames"] if f.get("face_tracks"))


def test_binding_and_track_text() -> None:
    from igate.viewer.rerun_log import binding_text, face_tracks_text

    row = {"hand_tracks": "7;9", "hand_face_tracks": "4;", "hand_binding_details": "pose;pose_ambiguous",
           "hand_gestures": "DOWN;CENTER", "operator_track": 4, "face_tracks": "4;5",
           "face_track_similarity": "0.9990;0.8974", "face_track_authorized": "1;0"}
    assert binding_text(row) == "hand 7 DOWN -> face 4 (operator), pose; hand 9 CENTER -> not bound, pose_ambiguous"
    assert face_tracks_text(row) == "track 4 S=0.9990 authorized (operator); track 5 S=0.8974"
    assert binding_text({"hand_tracks": ""}) == "" and face_tracks_text({}) == ""


def test_bad_inputs_are_one_line_errors(tmp_path: Path) -> None:
    with pytest.raises(ViewError, match=r"\.rrd"):
        export_run(GOLDEN, tmp_path / "x.txt")
    with pytest.raises(ViewError, match="does not exist"):
        export_run(GOLDEN, tmp_path / "nope" / "x.rrd")
    with pytest.raises(ViewError, match="--record-video"):
        export_run(GOLDEN, tmp_path / "x.rrd", perception=True)
    p = subprocess.run([sys.executable, "-m", "igate", "view", str(tmp_path / "no-run")],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode != 0 and "Traceback" not in p.stderr
    assert str(tmp_path / "no-run") in p.stderr


@pytest.mark.slow
def test_file_camera_run_with_perception_logs_video_landmarks_and_faces(tmp_path: Path, shared_data: Path) -> None:
    from igate.config import load_config
    from igate.runtime.fly import FlyOptions, run_fly

    video = shared_data / "videos" / "gesture_recognizer_test_video.mp4"
    cfg = load_config(overrides=[f"run.runs_dir={str(tmp_path / 'runs')!r}"])
    run_dir = run_fly(cfg, FlyOptions(drone="none", camera=str(video), headless=True, record_video=True,
                                      command_line=["test"]))
    res = export_run(run_dir, tmp_path / "f.rrd", perception=True)
    rows = entity_rows(res.path)
    frames = load_run(run_dir).tables["frames"]
    assert res.video_samples == len(frames) == rows["/camera/video"] == 195
    # the same schedule as the flight: landmarks exactly where the run read a hand
    hand_frames = sum(1 for f in frames if f["hands_ran"] and (f["n_hands"] or 0) > 0)
    assert res.hand_frames == hand_frames > 20
    face_frames = sum(1 for f in frames if f["faces_ran"] and (f["n_faces"] or 0) > 0)
    assert res.face_frames == face_frames > 20
    assert rows["/camera/hands/0"] >= hand_frames


def _emulator_flight(tmp_path: Path, **fly_kw) -> Path:
    """A short hover-locked flight of the demo scene on the real emulator over UDP."""
    from igate.clock import SYSTEM_CLOCK
    from igate.config import load_config
    from igate.demo.scene import build_scene
    from igate.emulator.local import start_local_emulator
    from igate.runtime.fly import FlyOptions, run_fly

    scene, script = build_scene(clock=SYSTEM_CLOCK)
    emu = start_local_emulator(clock=SYSTEM_CLOCK, scene=scene)
    script.emulator = emu
    cfg = load_config(overrides=[f"run.runs_dir={str(tmp_path / 'runs')!r}"])
    try:
        return run_fly(cfg, FlyOptions(drone="emulator", camera="drone", emulator=emu, hover_lock=True,
                                       headless=True, command_line=["t"], **fly_kw))
    finally:
        emu.stop()


@pytest.mark.slow
def test_emulator_flight_video_is_the_tellos_own_h264(tmp_path: Path) -> None:
    run_dir = _emulator_flight(tmp_path, max_duration_s=5.0, record_video=True)
    index = load_run(run_dir).tables["video_index"]
    with_frames = [r for r in index if str(r.get("seqs") or "").strip()]
    res = export_run(run_dir, tmp_path / "e.rrd")
    rows = entity_rows(res.path)
    assert res.video_samples == len(with_frames) == rows["/camera/video"] >= 100
    # the samples are the received bytes, not re-encoded: the .rrd is about the size of video.h264
    assert res.path.stat().st_size < 3 * (run_dir / "video.h264").stat().st_size + 500_000


def test_live_sink_records_what_the_export_records(tmp_path: Path) -> None:
    """The flight's sink (rows as the run writer gets them, logged on its own thread) and the
    offline export give the same entities and counts for the same rows."""
    from igate.viewer.sink import RerunSink

    run = load_run(GOLDEN)
    sink = RerunSink(recording_id="live", tau_on=0.95, tau_off=0.93, rrd_path=str(tmp_path / "live.rrd"))
    for table in ("frames", "decisions", "commands", "telemetry", "trials", "events"):
        for row in run.tables[table]:
            sink.write(table, row)
    sink.close()
    assert sink.dropped == 0 and sink.logged == sum(len(run.tables[t]) for t in
                                                      ("frames", "decisions", "commands", "telemetry", "trials", "events"))
    offline = export_run(GOLDEN, tmp_path / "off.rrd")
    assert entity_rows(tmp_path / "live.rrd") == entity_rows(offline.path)


@pytest.mark.slow
def test_fly_rerun_records_the_flight_live(tmp_path: Path) -> None:
    """`igate fly --rerun PATH` on the emulator: the Tello's own H.264, the face boxes and every
    decision reach the recording through the sink (off the control loop); the manifest marks it."""
    import json

    rrd = tmp_path / "live.rrd"
    run_dir = _emulator_flight(tmp_path, max_duration_s=6.0, rerun_path=str(rrd))
    run = load_run(run_dir)
    rows = entity_rows(rrd)
    assert rows["/decision"] == len(run.tables["decisions"]) > 20
    assert rows["/camera/video"] >= 100  # one sample per access unit that decoded to a frame
    assert rows.get("/camera/faces", 0) >= sum(1 for f in run.tables["frames"] if f["faces_ran"]) > 5
    assert rows["/telemetry/battery_pct"] == len(run.tables["telemetry"])
    # the face tracks of every face frame that had one (command provenance, issue 16)
    n_tracked = sum(1 for f in run.tables["frames"] if f.get("face_tracks"))
    assert n_tracked > 5 and rows.get("/identity/tracks", 0) == n_tracked
    m = json.loads((run_dir / "manifest.json").read_text())
    assert m["biometric_data"]["rerun_recording"] == str(rrd)
