"""The live view: a flight's recording served to Rerun's web viewer on 127.0.0.1, opened in a
real headless browser (Debian's chromium, driven by Playwright with ``executable_path``).

The viewer draws into a canvas, so the test compares a screenshot of a short recording (real
H.264 of a real photo, an authorized face box) with one of an empty recording, and asserts the
difference where the camera view is, and the authorized-green face box inside it.
"""

from __future__ import annotations

import socket
import subprocess
import sys
import time

import numpy as np
import pytest

pytest.importorskip("rerun", reason="the viewer extra (rerun-sdk) is part of .[test]")
playwright_api = pytest.importorskip("playwright.sync_api", reason="playwright is part of .[test]")

from browser import CHROMIUM_ARGS, ensure_chromium  # noqa: E402

from igate.viewer.rerun_log import AUTHORIZED_RGB  # noqa: E402

SERVE = r"""
import sys, time, cv2, numpy as np
from types import SimpleNamespace
from matplotlib import cbook
from igate.emulator.encoder import H264Encoder
from igate.perception.types import FaceDetection
from igate.viewer.sink import RerunSink
web, grpc, empty = int(sys.argv[1]), int(sys.argv[2]), sys.argv[3] == "empty"
sink = RerunSink(recording_id="web-test", tau_on=0.95, tau_off=0.93, serve=True, web_port=web, grpc_port=grpc)
if not empty:
    img = cv2.resize(cv2.imread(cbook.get_sample_data("grace_hopper.jpg", asfileobj=False)), (960, 720))
    face = FaceDetection(box_norm=(0.3, 0.1, 0.4, 0.5), keypoints_norm=np.full((6, 2), 0.5), score=0.9, seq=1,
                         t_rx=0.0, image_w_px=960, image_h_px=720)
    with H264Encoder() as enc:
        for i in range(45):
            ef = enc.encode(img)
            data = b"".join(b"\x00\x00\x00\x01" + n for n in ef.nals)
            sink.access_unit(SimpleNamespace(t_rx=i / 30, data=data, is_idr=ef.is_idr), [i + 1])
            sink.perception(seq=i + 1, t_s=i / 30, hands=None, faces=[face], width_px=960, height_px=720,
                            face_labels=["S=0.981 authorized"])
            sink.write("decisions", {"t": i / 30, "seq": i + 1, "mode": "FACE_FOLLOW", "reason": "following",
                                     "cmd_lr": 0, "cmd_fb": 10, "cmd_ud": 0, "cmd_yaw": 5})
print(sink.url, flush=True)
sys.stdin.read()  # serve until the test closes our stdin
sink.close()
"""


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _serve(kind: str) -> tuple[subprocess.Popen, str]:
    p = subprocess.Popen([sys.executable, "-c", SERVE, str(_free_port()), str(_free_port()), kind],
                         stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    url = p.stdout.readline().strip()
    if not url.startswith("http://127.0.0.1:"):
        p.kill()
        pytest.fail(f"the viewer did not start: {p.stderr.read()[-2000:]}")
    return p, url


def _green_pixels(shot: np.ndarray) -> int:
    """Pixels of the authorized face-box colour (RGB, +-40 per channel) in the camera view (left 60%)."""
    cam = shot[60:, : int(shot.shape[1] * 0.6)].astype(int)
    return int((np.abs(cam - np.array(AUTHORIZED_RGB)).max(axis=2) <= 40).sum())


def _screenshot(page, path) -> np.ndarray:
    import cv2

    page.screenshot(path=str(path), timeout=120_000)  # a software-GL frame under load can take long
    return cv2.cvtColor(cv2.imread(str(path)), cv2.COLOR_BGR2RGB)


@pytest.mark.slow
def test_served_flight_renders_video_and_overlays_in_a_headless_browser(tmp_path) -> None:
    chromium = ensure_chromium()
    shots: dict[str, np.ndarray] = {}
    with playwright_api.sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=chromium, headless=True, args=CHROMIUM_ARGS)
        try:
            for kind in ("data", "empty"):
                proc, url = _serve(kind)
                try:
                    page = browser.new_page(viewport={"width": 1280, "height": 800})
                    page.goto(url, timeout=120_000)
                    page.wait_for_selector("canvas", timeout=120_000)
                    time.sleep(8.0)  # the wasm viewer compiles its shaders on SwiftShader first
                    # A software-rendered WebGL viewer fetching over gRPC: poll (bounded, real time)
                    # until the face box is drawn, or for the empty recording a fixed settle time.
                    deadline = time.monotonic() + (120.0 if kind == "data" else 15.0)
                    while True:
                        time.sleep(2.0)
                        shot = _screenshot(page, tmp_path / f"{kind}.png")
                        if (kind == "data" and _green_pixels(shot) > 200) or time.monotonic() > deadline:
                            break
                    shots[kind] = shot
                    page.close()
                finally:
                    proc.stdin.close()
                    proc.wait(30)
        finally:
            browser.close()
    data, empty = shots["data"], shots["empty"]
    assert _green_pixels(data) > 200, "no authorized face box drawn (see data.png)"
    assert _green_pixels(empty) < 50
    cam = slice(60, None), slice(0, int(data.shape[1] * 0.6))
    diff = np.abs(data[cam].astype(int) - empty[cam].astype(int)).mean()
    assert diff > 10, f"the camera view barely differs from an empty recording ({diff:.1f})"
