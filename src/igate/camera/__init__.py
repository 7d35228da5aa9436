"""Frame sources other than the drone: video files and webcams (the paper's webcam harness).

Every source implements :class:`igate.frames.FrameSource`:
``get(newer_than_seq=..., timeout_s=...) -> FrameRead | None``, ``start()``,
``stop()`` (``close()`` is the same), ``with source:`` and ``exhausted`` (a file
that has ended).
"""
