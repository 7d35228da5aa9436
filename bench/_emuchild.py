"""The benchmark emulator child: ``python -m bench._emuchild '<json spec>'``.

Runs :class:`igate.emulator.Emulator` on 127.0.0.2 with the spec's ports, scene and
fan-out, writes ``<log_dir>/ready`` once serving, and reads scene commands from stdin
until EOF (which stops it):

* ``faces N`` -- replace the scene's boards by the operator plus N-1 bystanders;
* ``hand on`` / ``hand off`` -- the pointing hand (UP and DOWN alternate per appearance);
* ``hand2 on`` / ``hand2 off`` -- the second hand (scene spec ``"hand2": true``; shown from the start).

Scene specs: ``{"kind": "default"}`` (the emulator's default scene) or
``{"kind": "faces", "n": N, "hand": bool, "hand_on_s": s, "hand_period_s": s}``
(a hand duty cycle: visible ``hand_on_s`` of every ``hand_period_s``), optionally ``"hand2": true``.
"""

from __future__ import annotations

import json
import sys
import threading
from pathlib import Path


def main(argv: list[str]) -> int:
    spec = json.loads(argv[0])
    from igate.emulator import Emulator
    from igate.emulator.camera import default_scene

    from bench._scenes import faces_scene

    sc = spec["scene"]
    holder: dict = {}

    def pose():
        return holder["emu"].pose()

    if sc.get("kind") == "faces":
        scene = faces_scene(int(sc.get("n", 1)), pose_fn=pose, hand=bool(sc.get("hand", False)),
                            second_hand=bool(sc.get("hand2", False)))
    else:
        scene = default_scene()
    state = {"hand_forced": None, "appearance": 0, "was_visible": False}
    on_s, period_s = float(sc.get("hand_on_s", 0.0)), float(sc.get("hand_period_s", 0.0))
    base_script = scene.script
    hands_imgs = None

    def script(s, t_s: float) -> None:
        nonlocal hands_imgs
        if base_script is not None:
            base_script(s, t_s)
        hand = next((b for b in s.billboards if b.name == "hand"), None)
        if hand is None:
            return
        if state["hand_forced"] is not None:
            vis = state["hand_forced"]
        elif period_s > 0:
            vis = (t_s % period_s) < on_s
        else:
            vis = True
        if vis and not state["was_visible"]:
            state["appearance"] += 1
            if hands_imgs is None:
                from igate.demo.scene import hand_images

                hands_imgs = hand_images()
            hand.image = hands_imgs["UP" if state["appearance"] % 2 else "DOWN"]
        state["was_visible"] = vis
        hand.visible = vis

    scene.script = script
    emu = Emulator(ip="127.0.0.2", command_port=int(spec["command_port"]), state_port=int(spec["state_port"]),
                   video_port=int(spec["video_port"]), video_fanout=[tuple(a) for a in spec.get("fanout", [])],
                   fps=float(spec.get("fps", 30.0)), log_dir=spec["log_dir"], scene=scene)
    holder["emu"] = emu
    with emu:
        Path(spec["log_dir"], "ready").write_text("ok")
        for line in sys.stdin:
            parts = line.split()
            if not parts:
                continue
            if parts[0] == "faces" and len(parts) == 2:
                new = faces_scene(int(parts[1]), pose_fn=pose, hand=any(b.name == "hand" for b in scene.billboards))
                base_script = new.script
                scene.billboards = new.billboards  # one reference swap: the renderer sees old or new
            elif parts[0] == "hand" and len(parts) == 2:
                state["hand_forced"] = parts[1] == "on"
            elif parts[0] == "hand2" and len(parts) == 2:
                for b in scene.billboards:
                    if b.name == "hand2":
                        b.visible = parts[1] == "on"
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
