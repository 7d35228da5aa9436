"""igate.emulator: a protocol-faithful Tello EDU on UDP, for tests and benchmarks.

Modules (one concept each):
  server   -- :class:`Emulator` (sockets, threads, pacing) and :func:`run_emulator`
  drone    -- :class:`SdkDrone`, the SDK 2.0 command/state behaviour (no sockets)
  flight   -- :class:`FlightModel`, the kinematic model and its constants
  camera   -- pinhole camera calibrated to the paper's optics, billboards, scene
  encoder  -- libx264 encoding and Tello-style 1460-byte packetisation
  counter  -- the in-image frame counter (:func:`draw_counter`, :func:`read_counter`)
  faults   -- :class:`FaultConfig` seeded per-channel fault injection
  log      -- :class:`EmulatorLog`, what was received, sent and where the aircraft was

Typical test use::

    with Emulator(ip="127.0.0.2", command_port=0, state_port=my_state_port) as emu:
        sock.sendto(b"command", emu.command_address)
"""

from igate.emulator.camera import Billboard, CameraPose, PinholeCamera, Renderer, Scene, default_scene, face_billboard
from igate.emulator.counter import draw_counter, read_counter
from igate.emulator.drone import DroneBehaviour, SdkDrone
from igate.emulator.faults import FaultConfig
from igate.emulator.flight import FlightModel, Phase, Pose
from igate.emulator.log import EmulatorLog
from igate.emulator.server import Emulator, run_emulator

__all__ = [
    "Emulator",
    "run_emulator",
    "SdkDrone",
    "DroneBehaviour",
    "FaultConfig",
    "FlightModel",
    "Phase",
    "Pose",
    "EmulatorLog",
    "Scene",
    "Billboard",
    "CameraPose",
    "PinholeCamera",
    "Renderer",
    "default_scene",
    "face_billboard",
    "draw_counter",
    "read_counter",
]
