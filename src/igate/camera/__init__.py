"""Frame sources other than the drone: video files and webcams (the paper's webcam harness).

Every source offers the latest-frame-buffer contract of ``igate.drone.video``:
``get(newer_than_seq=..., timeout_s=...) -> FrameRead | None``, plus ``start()``,
``close()`` and ``exhausted`` (a file that has ended).
"""
