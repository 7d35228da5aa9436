"""IGate: identity-gated gesture control for the DJI Tello EDU.

See README.md for the tour; the specification is the paper in ``shared/paper``.
"""

__version__ = "0.1.0"
