"""Servo buses: Dynamixel and Feetech drivers, a byte-level emulator, and the safe streamer.

`play_trajectory` and the live loop run the control loops in a bus process of their own
(`server`, fed by `client`), which locks the ports (`portlock`) and arms the servos' Bus
Watchdog where they have one (`watchdog`); `tracking` stops a joint that does not follow.
What each servo family is (control table, framing both ways, quirks) lives in
`dyadbot.servos`, one package per vendor, found by `servos.registry.vendor_for(protocol)`.

Public API:
    play_trajectory(traj, ports, robots=None, options=None) -> PlayReport  (serial ports;
        `dyadbot.drive.play_trajectory` takes Reachy Mini daemons too)
    PlayOptions, PlayReport, StreamSettings
    stop_on_signals(control)  (SIGINT/SIGTERM → hold, then torque off; also used by the live loop)
    open_robot(robot, port) -> RobotBus;  record_trajectory(robot_bus, fps=..., duration=...)
    scan_port(port, ...) -> list[FoundServo]
    BusEmulator, FaultPlan  (dyadbot.bus.emulator)
    load_calibration / save_calibration / Calibration
    errors: BusError (InputError) and subclasses (PortBusyError, ...), BusFault, BusLost,
    BusProcessDied
"""

from dyadbot.bus.calibration import Calibration, load_calibration, save_calibration
from dyadbot.bus.connect import RobotBus, open_robot
from dyadbot.bus.errors import (
    BusError,
    BusFault,
    BusLost,
    BusProcessDied,
    CalibrationError,
    PortBusyError,
    PortNotFoundError,
    ServoMismatchError,
    TrajectoryMismatchError,
)
from dyadbot.bus.play import PlayOptions, PlayReport, play_trajectory
from dyadbot.bus.record import record_trajectory
from dyadbot.bus.scan import FoundServo, scan_port
from dyadbot.bus.signals import stop_on_signals
from dyadbot.bus.streamer import StreamSettings

__all__ = [
    "BusError", "BusFault", "BusLost", "BusProcessDied", "Calibration", "CalibrationError", "FoundServo",
    "PlayOptions", "PlayReport", "PortBusyError", "PortNotFoundError", "RobotBus", "ServoMismatchError", "StreamSettings",
    "TrajectoryMismatchError", "load_calibration", "open_robot", "play_trajectory", "record_trajectory",
    "save_calibration", "scan_port", "stop_on_signals",
]
