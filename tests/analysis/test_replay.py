"""`igate replay`: perception -> gate -> arbiter again on a recorded run (issue 7).

The source run is a deterministic `igate fly --record-video` on the real test video
(file camera, no drone), with the cued-hold protocol and a scripted trial running.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from igate.config import load_config
from igate.runlog import load_run
from igate.runtime.fly import FlyOptions, run_fly
from igate.runtime.replay import (DECISION_KEYS, ReplayError, ablation_figures, changed_keys, compare_decisions,
                                  needs_reembed, replay_run)

SCRIPT = """
- {id: hand-appears, kind: webcam, cue: show a hand, start_s: 0.0, end_s: 7.0, expected: "*->GESTURE"}
- {id: impostor-window, kind: webcam, cue: impostor, start_s: 1.0, end_s: 2.0}
"""


@pytest.fixture(scope="module")
def recorded(tmp_path_factory, shared_data: Path) -> Path:
    out = tmp_path_factory.mktemp("replay_runs")
    script = out / "trials.yaml"
    script.write_text(SCRIPT)
    cfg = load_config(overrides=[f"run.runs_dir={str(out / 'runs')!r}"])
    video = shared_data / "videos" / "gesture_recognizer_test_video.mp4"
    return run_fly(cfg, FlyOptions(drone="none", camera=str(video), headless=True, record_video=True,
                                   protocol="cued-holds", holds_rounds=1, trials=str(script),
                                   command_line=["test"]))


@pytest.fixture(scope="module")
def unchanged(recorded: Path, tmp_path_factory) -> Path:
    return replay_run(recorded, [], runs_dir=tmp_path_factory.mktemp("replays")).path


def test_record_video_marks_the_manifest_biometric(recorded: Path) -> None:
    m = json.loads((recorded / "manifest.json").read_text())
    assert m["biometric_data"]["raw_video"] is True
    assert m["recording"]["kind"] == "file" and len(m["recording"]["sha256"]) == 64


def test_replay_with_unchanged_parameters_reproduces_the_decisions_exactly(recorded: Path, unchanged: Path) -> None:
    a = load_run(recorded).tables["decisions"]
    b = load_run(unchanged).tables["decisions"]
    assert len(a) == 195
    assert compare_decisions(a, b) == []
    # not vacuous: the recorded decisions move between modes and carry commands
    assert {"HOVER", "GESTURE"} <= {d["mode"] for d in a}
    assert any(d["cmd_lr"] or d["cmd_ud"] or d["cmd_yaw"] or d["cmd_fb"] for d in a)
    # frames agree too (perception reran on the same images)
    fa, fb = load_run(recorded).tables["frames"], load_run(unchanged).tables["frames"]
    for k in ("seq", "n_hands", "gesture", "n_faces", "similarity", "authorized", "gate_reason"):
        assert [r[k] for r in fa] == [r[k] for r in fb], k
    # the recorded scores were applied on the same steps
    ea, eb = load_run(recorded).tables["embeds"], load_run(unchanged).tables["embeds"]
    assert len(ea) >= 40
    assert [(r["step_index"], r["score"]) for r in ea] == [(r["step_index"], r["score"]) for r in eb]


def test_replay_manifest_records_source_and_overrides(recorded: Path, unchanged: Path) -> None:
    m = json.loads((unchanged / "manifest.json").read_text())
    assert m["replay_of"]["name"] == recorded.name
    assert m["replay"] == {"overrides": [], "identity": "recorded", "reembed_because": [], "changed": {}}
    assert m["biometric_data"]["raw_video"] is False  # the replay keeps no video
    assert not (unchanged / "video.h264").exists()
    # trials and their windows are copied, so trial figures still compute
    assert [t["trial_id"] for t in load_run(unchanged).tables["trials"]] == \
           [t["trial_id"] for t in load_run(recorded).tables["trials"]]


def test_a_changed_gate_parameter_changes_the_replayed_decisions(recorded: Path, tmp_path: Path) -> None:
    # Hysteresis off is tau_off = tau_on with k = 1; here a threshold above every score of
    # the operator: the gate never opens, so no GESTURE and nothing authorized.
    res = replay_run(recorded, ["identity.dlib.tau_on=0.9999", "identity.dlib.tau_off=0.9999", "identity.k=1"],
                     runs_dir=tmp_path)
    assert res.identity_mode == "recorded"
    assert res.changed["identity.k"] == (3, 1)
    m = json.loads((res.path / "manifest.json").read_text())
    assert m["replay"]["overrides"][2] == "identity.k=1"
    assert m["config"]["identity"]["dlib"]["tau_on"] == 0.9999
    after = load_run(res.path).tables["decisions"]
    assert not any(d["authorized"] for d in after)
    assert "GESTURE" not in {d["mode"] for d in after}
    figs_before, figs_after = ablation_figures(recorded), ablation_figures(res.path)
    assert figs_before["authorized_share"] > 0.8 and figs_after["authorized_share"] == 0.0
    # every scored frame is now below tau_off: all "background"
    assert figs_after["background_share"] == 1.0
    assert compare_decisions(load_run(recorded).tables["decisions"], after) != []


def test_ablation_figures_by_hand(recorded: Path) -> None:
    run = load_run(recorded)
    f = ablation_figures(recorded)
    frames = run.tables["frames"]
    assert f["authorized_share"] == pytest.approx(sum(bool(r["authorized"]) for r in frames) / len(frames))
    decs = run.tables["decisions"]
    n_switch = sum(d["mode"] != d["prev_mode"] for d in decs)
    assert n_switch >= 1
    assert f["mode_switches_per_min"] == pytest.approx(n_switch / ((decs[-1]["t"] - decs[0]["t"]) / 60))
    imp = [r for r in frames if 1.0 <= r["t_rx"] <= 2.0]
    assert f["impostor_authorized_share"] == pytest.approx(sum(bool(r["authorized"]) for r in imp) / len(imp))


def test_reembed_is_forced_by_keys_that_change_embeddings() -> None:
    base = load_config().to_dict()
    assert needs_reembed(changed_keys(base, load_config(overrides=["identity.k=1"]).to_dict())) == []
    assert needs_reembed(changed_keys(base, load_config(overrides=["identity.max_crop_age_s=1e9"]).to_dict())) == []
    assert needs_reembed(changed_keys(base, load_config(overrides=["identity.crop='padded'"]).to_dict())) == [
        "identity.crop"]
    assert needs_reembed(changed_keys(base, load_config(overrides=["perception.faces_every_n=2"]).to_dict())) == [
        "perception.faces_every_n"]


def test_a_run_without_recording_is_refused(tmp_path: Path) -> None:
    from igate.runlog.manifest import build_manifest
    from igate.runlog.writer import RunWriter

    w = RunWriter.create(tmp_path, name="plain")
    w.write_manifest(build_manifest(config=load_config().to_dict(), command_line=["x"]))
    w.close()
    with pytest.raises(ReplayError, match="--record-video"):
        replay_run(tmp_path / "plain", [])


def test_a_bad_override_is_a_clear_error(recorded: Path) -> None:
    from igate.config import ConfigError

    with pytest.raises(ConfigError, match="identity.nope"):
        replay_run(recorded, ["identity.nope=1"])


def test_cued_holds_during_the_flight(recorded: Path) -> None:
    from igate.analysis.gesture_eval import load_hold_records

    trials = load_run(recorded).tables["trials"]
    holds = [t for t in trials if t["kind"] == "cued_hold"]
    # the 7.8 s video reaches the first hold's recording window (cue at 0, record 5-11 s)
    assert holds and holds[0]["trial_id"] == "hold-00"
    assert holds[0]["t_end"] - holds[0]["t_start"] == pytest.approx(6.0)
    rec = load_hold_records(recorded / "holds.csv")
    assert set(rec.hold_id.astype(int).tolist()) == {0}
    assert set(rec.cue.tolist()) == {holds[0]["cue"]}
    frames = load_run(recorded).tables["frames"]
    expect = [r for r in frames if r["hands_ran"] and holds[0]["t_start"] <= r["t_rx"] <= holds[0]["t_end"]]
    assert len(rec.hold_id) == len(expect) > 0
    scripted = {t["trial_id"]: t for t in trials if t["notes"] == "scripted"}
    assert scripted["hand-appears"]["expected_transition"] == "*->GESTURE"


@pytest.mark.slow
def test_replay_reembeds_when_embedding_parameters_change(recorded: Path, tmp_path: Path) -> None:
    res = replay_run(recorded, ["identity.padded_crop_margin=0.3"], runs_dir=tmp_path)
    assert res.identity_mode == "reembedded"
    m = json.loads((res.path / "manifest.json").read_text())
    assert m["replay"]["reembed_because"] == ["identity.padded_crop_margin"]
    run = load_run(res.path)
    assert len(run.tables["decisions"]) == 195
    assert len(run.tables["embeds"]) >= 40  # every detection embedded again
    assert ablation_figures(res.path)["authorized_share"] > 0.8  # the re-enrolled operator


@pytest.mark.slow
def test_replay_of_an_emulator_flight_over_udp_is_exact(tmp_path: Path) -> None:
    """Real H.264 over loopback UDP, the embedder asynchronous in its own process."""
    from igate.clock import SYSTEM_CLOCK
    from igate.demo.scene import build_scene
    from igate.emulator.local import start_local_emulator

    scene, script = build_scene(clock=SYSTEM_CLOCK)
    emu = start_local_emulator(clock=SYSTEM_CLOCK, scene=scene)
    script.emulator = emu
    cfg = load_config(overrides=[f"run.runs_dir={str(tmp_path)!r}"])
    try:
        run = run_fly(cfg, FlyOptions(drone="emulator", camera="drone", emulator=emu, hover_lock=True,
                                      headless=True, max_duration_s=8.0, record_video=True, command_line=["t"]))
    finally:
        emu.stop()
    src = load_run(run)
    assert len(src.tables["video_index"]) >= 100 and (run / "video.h264").stat().st_size > 10_000
    assert src.tables["embeds"], "the live embedder applied scores"
    res = replay_run(run, [], runs_dir=tmp_path / "replays")
    assert compare_decisions(src.tables["decisions"], load_run(res.path).tables["decisions"], keys=DECISION_KEYS) == []
