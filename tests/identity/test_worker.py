"""The embedder process: same embeddings as in-process, latest-wins hand-off, a 10 Hz
control-like loop keeps transmitting while dlib runs, typed start-up errors, a dead child."""

from __future__ import annotations

import os
import signal
import socket
import time

import cv2
import numpy as np
import pytest

from igate.clock import ManualClock, SystemClock
from igate.config import IdentityConfig
from igate.identity.embedder import EmbedderSpec, EmbedderWorkerError
from igate.identity.enrol import Template
from igate.identity.gate import SchmittGate
from igate.identity.live import IdentityStep
from igate.identity.worker import EmbedderWorker
from igate.perception.types import FaceDetection

from face_helpers import largest_face, load_bgr

WAIT_S = 60.0  # generous bound for a loaded 2-core machine; normal results take ~0.1-0.3 s


def wait_results(worker, *, n=1, timeout_s=WAIT_S):
    got = []
    deadline = time.monotonic() + timeout_s
    while len(got) < n:
        got += worker.poll()
        if time.monotonic() > deadline:
            raise AssertionError(f"only {len(got)}/{n} results within {timeout_s} s; stats {worker.stats}")
        time.sleep(0.005)
    return got


def with_time(det: FaceDetection, *, seq: int, t_rx: float) -> FaceDetection:
    return FaceDetection(det.box_norm, det.keypoints_norm, det.score, seq, t_rx, det.image_w_px, det.image_h_px)


@pytest.fixture(scope="module")
def face(shared_data, face_detector):
    img = load_bgr(shared_data / "images" / "google_samples" / "thumbs_up.jpg")
    return cv2.cvtColor(img, cv2.COLOR_BGR2RGB), largest_face(face_detector, img)


@pytest.fixture(scope="module")
def dlib_worker():
    w = EmbedderWorker(EmbedderSpec(), max_faces=2, max_crop_age_s=0.35, clock=SystemClock())
    w.start(wait=True, timeout_s=WAIT_S)
    yield w
    w.close()
    assert w._proc is None


def test_worker_embeddings_equal_in_process_ones(dlib_worker, dlib_embedder, face):
    rgb, det = face
    assert dlib_worker.embedder_id == dlib_embedder.embedder_id and dlib_worker.dim == 128
    now = dlib_worker.clock.now()
    assert dlib_worker.submit(rgb, [with_time(det, seq=7, t_rx=now)]) == "dispatched"
    (res,) = wait_results(dlib_worker)
    assert res.seq == 7 and res.t_rx == now and res.embeddings.shape == (1, 128)
    np.testing.assert_allclose(res.embeddings[0], dlib_embedder.embed(rgb, det), atol=1e-6)
    assert res.compute_ms > 0 and res.t_result >= res.t_submitted


def test_latest_wins_while_busy(dlib_worker, face):
    rgb, det = face
    dlib_worker.poll()
    s0 = dlib_worker.stats.pending_replaced
    now = dlib_worker.clock.now()
    outcomes = [dlib_worker.submit(rgb, [with_time(det, seq=100 + i, t_rx=now)]) for i in range(5)]
    assert outcomes[0] == "dispatched" and outcomes[1:] == ["pending"] * 4
    assert dlib_worker.stats.pending_replaced - s0 == 3
    first = wait_results(dlib_worker)
    assert [r.seq for r in first] == [100]
    # the pending one (the latest, seq 104) went out when the first result was polled,
    # unless it went stale meanwhile on a badly loaded machine
    if dlib_worker.busy:
        (second,) = wait_results(dlib_worker)
        assert second.seq == 104
    else:
        assert dlib_worker.stats.pending_dropped_stale >= 1


def test_select_faces_keeps_the_largest_fresh_ones():
    w = EmbedderWorker(EmbedderSpec(), max_faces=2, max_crop_age_s=0.35, clock=ManualClock())
    kp = np.full((6, 2), 0.5)
    mk = lambda side, t: FaceDetection((0.1, 0.1, side, side), kp, 0.9, 1, t, 640, 480)  # noqa: E731
    dets = [mk(0.1, 10.0), mk(0.3, 10.0), mk(0.5, 9.0), mk(0.2, 10.0)]  # the biggest is stale
    chosen = w.select_faces(dets, now=10.2)
    assert [d.box_norm[2] for d in chosen] == [0.3, 0.2]
    assert w.stats.faces_stale == 1 and w.stats.faces_beyond_max == 1
    assert w.submit(np.zeros((480, 640, 3), np.uint8), dets) == "unhealthy"  # not started


def test_control_loop_keeps_transmitting_while_dlib_embeds(dlib_worker, face):
    """A 10 Hz RC-like loop on the main thread (submit + poll + one UDP datagram per tick)
    while the child embeds 2 faces per job back to back.  Counts, not speed: the receiver
    sees one datagram per tick, and we count *late ticks* (starting more than half a
    period after their deadline).  Measured here: 0/19 late with the worker process;
    5/13 late (38%) with the same dlib calls on a thread, which holds the GIL ~100 ms
    per face.  The bound (<= 20% late) is loose for a loaded 2-core machine."""
    rgb, det = face
    clock = dlib_worker.clock
    dlib_worker.poll()
    rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rx.bind(("127.0.0.1", 0))
    rx.setblocking(False)
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    two_faces = lambda t, seq: [with_time(det, seq=seq, t_rx=t), with_time(det, seq=seq, t_rx=t)]  # noqa: E731
    period_s = 0.1
    ticks = late = results = faces_embedded = 0
    next_tick = clock.now()
    try:
        while results < 8 and ticks < 600:
            now = clock.now()
            late += now - next_tick > period_s / 2
            dlib_worker.submit(rgb, two_faces(now, ticks))
            for r in dlib_worker.poll():
                results += 1
                faces_embedded += len(r.embeddings)
            tx.sendto(b"rc 0 0 0 0", rx.getsockname())
            ticks += 1
            next_tick += period_s
            clock.sleep(max(0.0, next_tick - clock.now()))
        received = 0
        deadline = time.monotonic() + 2.0
        while received < ticks and time.monotonic() < deadline:
            try:
                rx.recv(64)
                received += 1
            except BlockingIOError:
                time.sleep(0.001)
    finally:
        rx.close()
        tx.close()
    assert results >= 8 and faces_embedded >= 16
    assert received == ticks
    assert dlib_worker.stats.dispatched >= 8
    assert late <= 0.2 * ticks, (late, ticks, dlib_worker.stats)


def test_live_identity_opens_for_the_same_person(dlib_worker, dlib_embedder, shared_data, face_detector, face):
    img = load_bgr(shared_data / "images" / "google_samples" / "pointing_up.jpg")
    e = dlib_embedder.embed(cv2.cvtColor(img, cv2.COLOR_BGR2RGB), largest_face(face_detector, img))
    tpl = Template.from_embeddings(e[None], embedder_id=dlib_embedder.embedder_id)
    gate = SchmittGate.from_config(IdentityConfig(max_crop_age_s=30.0))  # freshness tested in test_gate
    live = IdentityStep(dlib_worker, tpl, gate, clock=dlib_worker.clock)
    dlib_worker.poll()
    while dlib_worker.busy:
        dlib_worker.poll()
        time.sleep(0.005)
    rgb, det = face
    bgr = cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR)
    state, upd = live.step(bgr, (with_time(det, seq=1, t_rx=dlib_worker.clock.now()),),
                           now=dlib_worker.clock.now(), step_index=0, seq=1)
    assert not state.authorized and state.n_faces == 1 and upd.submitted == 0
    assert live.submit_deferred() == 1  # live: the faces go out after the step's setpoint
    deadline = time.monotonic() + WAIT_S
    i = 1
    while state.score is None and time.monotonic() < deadline:
        time.sleep(0.005)
        state, upd = live.step(None, (), now=dlib_worker.clock.now(), step_index=i)
        i += 1
    assert state.authorized and state.score >= 0.95 and state.detection_age_s >= 0.0
    (score,) = [s for s in upd.scores] or [None]
    assert score is not None and score.to_record()["score"] == state.score and score.det_seq == 1


def test_startup_error_in_the_child_is_a_typed_error(tmp_path):
    bad = tmp_path / "corrupt.onnx"
    bad.write_bytes(b"\x00garbage" * 64)
    w = EmbedderWorker(EmbedderSpec(kind="arcface_onnx", model_path=str(bad)))
    try:
        with pytest.raises(EmbedderWorkerError, match="not a loadable ONNX model"):
            w.start(wait=True, timeout_s=WAIT_S)
    finally:
        w.close()


def test_a_dead_child_makes_the_worker_unhealthy_without_raising(tmp_path, face):
    from test_onnx_embedder import tiny_model

    events = []
    w = EmbedderWorker(EmbedderSpec(kind="arcface_onnx", model_path=str(tiny_model(tmp_path / "t.onnx"))),
                       max_restarts=0)  # no restart allowed: the loss itself must be loud
    w.on_event = lambda kind, detail: events.append((kind, detail))
    w.start(wait=True, timeout_s=WAIT_S)
    try:
        rgb, det = face
        assert w.dim == 8 and w.healthy
        assert w.submit(rgb, [with_time(det, seq=1, t_rx=w.clock.now())]) == "dispatched"
        wait_results(w)
        os.kill(w._proc.pid, signal.SIGKILL)
        w._proc.join(10)
        assert w.poll() == [] and not w.healthy and "lost" in (w.error or "")
        assert w.submit(rgb, [with_time(det, seq=2, t_rx=w.clock.now())]) == "unhealthy"
        assert w.status == "lost" and [k for k, _ in events] == ["embedder_died", "embedder_lost"]
        assert "code -9" in events[0][1]
    finally:
        w.close()


# --- issue 18 item 3: embedder death is detected, logged, restarted -- or said to be lost


def test_a_killed_embedder_is_restarted_with_a_new_segment_and_results_resume(tmp_path, face):
    from test_onnx_embedder import tiny_model

    events = []
    w = EmbedderWorker(EmbedderSpec(kind="arcface_onnx", model_path=str(tiny_model(tmp_path / "t.onnx"))))
    w.on_event = lambda kind, detail: events.append(kind)
    w.start(wait=True, timeout_s=WAIT_S)
    try:
        rgb, det = face
        assert w.status == "ok"
        old_pid, old_shm = w._proc.pid, w.shm_name
        os.kill(old_pid, signal.SIGKILL)
        w._proc.join(10)
        w.poll()
        assert events == ["embedder_died"] and w.restarts == 1 and w.status == "restarting"
        assert w._proc.pid != old_pid and w.shm_name != old_shm
        deadline = time.monotonic() + WAIT_S
        got = []
        while not got and time.monotonic() < deadline:  # the new child loads, then serves
            w.submit(rgb, [with_time(det, seq=3, t_rx=w.clock.now())])
            got = w.poll()
            time.sleep(0.01)
        assert got and got[0].embeddings.shape == (1, 8)
        assert w.status == "ok" and events == ["embedder_died", "embedder_restarted"] and w.healthy
    finally:
        w.close()


def test_an_embedder_that_cannot_come_back_is_declared_lost(tmp_path, face):
    from test_onnx_embedder import tiny_model

    model = tiny_model(tmp_path / "t.onnx")
    events = []
    w = EmbedderWorker(EmbedderSpec(kind="arcface_onnx", model_path=str(model)), max_restarts=2)
    w.on_event = lambda kind, detail: events.append(kind)
    w.start(wait=True, timeout_s=WAIT_S)
    try:
        model.write_bytes(b"\x00garbage" * 64)  # every new child now fails at start-up
        os.kill(w._proc.pid, signal.SIGKILL)
        deadline = time.monotonic() + WAIT_S
        while w.status != "lost" and time.monotonic() < deadline:
            w.poll()
            time.sleep(0.01)
        assert w.status == "lost" and w.restarts == 2
        assert events == ["embedder_died"] * 3 + ["embedder_lost"]
        rgb, det = face
        assert w.submit(rgb, [with_time(det, seq=1, t_rx=w.clock.now())]) == "unhealthy" and not w.healthy
    finally:
        w.close()


# --- issue 18 item 7: no face-crop segment survives a SIGKILL of the whole process group


def test_sigkill_of_the_process_group_leaves_no_segment_in_dev_shm(tmp_path):
    import subprocess
    import sys
    import textwrap

    from test_onnx_embedder import tiny_model

    model = tiny_model(tmp_path / "t.onnx")
    out = tmp_path / "shm_name"
    script = tmp_path / "host.py"
    script.write_text(textwrap.dedent(f"""
        import time
        from igate.identity.embedder import EmbedderSpec
        from igate.identity.worker import EmbedderWorker
        if __name__ == "__main__":
            w = EmbedderWorker(EmbedderSpec(kind="arcface_onnx", model_path={str(model)!r}))
            w.start(wait=True, timeout_s=120)
            open({str(out)!r}, "w").write(w._shm.name)  # (the name before any unlink)
            time.sleep(600)
    """))
    proc = subprocess.Popen([sys.executable, str(script)], start_new_session=True)
    try:
        deadline = time.monotonic() + 120
        while not (out.exists() and out.read_text()) and time.monotonic() < deadline:
            assert proc.poll() is None, "the host died before its embedder was ready"
            time.sleep(0.05)
        name = out.read_text()
        assert name
    finally:
        os.killpg(proc.pid, signal.SIGKILL)  # what systemd / docker do: the whole group at once
        proc.wait(10)
    time.sleep(0.2)
    leaked = os.path.exists(f"/dev/shm/{name}")
    if leaked:
        os.unlink(f"/dev/shm/{name}")  # do not leave the leak on the test host
    assert not leaked, f"/dev/shm/{name} outlived the processes"

