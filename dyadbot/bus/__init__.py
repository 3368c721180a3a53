"""Servo buses: Dynamixel and Feetech drivers, a byte-level emulator, and the safe streamer.

Public API:
    play_trajectory(traj, ports, robots=None, options=None) -> PlayReport
    PlayOptions, PlayReport, StreamSettings
    open_robot(robot, port) -> RobotBus;  record_trajectory(robot_bus, fps=..., duration=...)
    scan_port(port, ...) -> list[FoundServo]
    BusEmulator, FaultPlan  (dyadbot.bus.emulator)
    load_calibration / save_calibration / Calibration
    errors: BusError (InputError) and subclasses, BusFault, BusLost
"""

from dyadbot.bus.calibration import Calibration, load_calibration, save_calibration
from dyadbot.bus.connect import RobotBus, open_robot
from dyadbot.bus.errors import (
    BusError,
    BusFault,
    BusLost,
    CalibrationError,
    PortNotFoundError,
    ServoMismatchError,
    TrajectoryMismatchError,
)
from dyadbot.bus.play import PlayOptions, PlayReport, play_trajectory
from dyadbot.bus.record import record_trajectory
from dyadbot.bus.scan import FoundServo, scan_port
from dyadbot.bus.streamer import StreamSettings

__all__ = [
    "BusError", "BusFault", "BusLost", "Calibration", "CalibrationError", "FoundServo", "PlayOptions",
    "PlayReport", "PortNotFoundError", "RobotBus", "ServoMismatchError", "StreamSettings",
    "TrajectoryMismatchError", "load_calibration", "open_robot", "play_trajectory", "record_trajectory",
    "save_calibration", "scan_port",
]
