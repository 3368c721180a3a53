"""Open a robot's bus and prove it is the robot robot.toml describes, moving nothing.

Every joint's servo must answer a ping with the expected model number. When none answers,
the other baud rates of the family (and the other protocols) are tried so that the error can
say what is actually on the port.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

from dyadbot.bus.calibration import Calibration, joint_map, load_calibration
from dyadbot.bus.driver import ServoBus
from dyadbot.bus.errors import BusError, BusLost, ServoMismatchError
from dyadbot.bus.joints import JointMap
from dyadbot.robot import RobotDescription
from dyadbot.servos.registry import protocols, vendor_for

AUTO = "auto"


@dataclass
class RobotBus:
    """A verified connection: the robot, its open bus and its calibrated joints."""

    robot: RobotDescription
    bus: ServoBus
    joints: JointMap

    @property
    def port(self) -> str:
        return self.bus.path

    def close(self) -> None:
        self.bus.close()


def open_robot(robot: RobotDescription, port: str, *, calibration: Calibration | None | str = AUTO,
               timeout_ms: float | None = None, retries: int | None = None) -> RobotBus:
    """Open `port`, check every servo of `robot` is there and is the right model."""
    cal = load_calibration(robot) if calibration == AUTO else calibration
    jm = joint_map(robot, cal)  # type: ignore[arg-type]
    bus = ServoBus(vendor_for(robot.bus.protocol), port, robot.bus.baudrate,
                   timeout_ms=robot.bus.timeout_ms if timeout_ms is None else timeout_ms,
                   retries=robot.bus.retries if retries is None else retries).open()
    try:
        verify_servos(bus, robot, jm)
        set_return_delay(bus, robot)
    except BaseException:
        bus.close()
        raise
    return RobotBus(robot, bus, jm)


def verify_servos(bus: ServoBus, robot: RobotDescription, jm: JointMap) -> None:
    try:
        models = {j.id: bus.ping(j.id, attempts=3) for j in robot.joints}
        if None in models.values():
            # a second chance after a pause: a bus just opened (or powered up, or a busy
            # host that was away for a few milliseconds) can miss the first pings
            time.sleep(0.05)
            models.update({i: bus.ping(i, attempts=3) for i, m in models.items() if m is None})
    except BusLost as e:
        raise BusError(str(e)) from None
    missing = [i for i, m in models.items() if m is None]
    where = f"on {bus.path} at {bus.baudrate} baud"
    if len(missing) == len(models):
        raise BusError(_nothing_answers(bus, robot))
    if missing:
        found = sorted(set(models) - set(missing))
        raise ServoMismatchError(
            f"{jm.labels(missing)} of {robot.name} did not answer {where} (found ids "
            f"{', '.join(map(str, found))}); check their cables and power, and their ids with "
            f"`dyadbot scan --port {bus.path}`"
        )
    expected = robot.servo.model_number
    wrong = {i: m for i, m in models.items() if m != expected}
    if wrong:
        sid, model = next(iter(sorted(wrong.items())))
        raise ServoMismatchError(
            f"{jm.joint_label(sid)} {where} is model {model} ({bus.table.model_name(model)}) but "
            f"robot.toml of {robot.name} expects {expected} ({robot.servo.model}); fix [servo] "
            f"model_number in {robot.path} or connect the right robot"
        )


def _nothing_answers(bus: ServoBus, robot: RobotDescription) -> str:
    ids = [j.id for j in robot.joints][:2]
    base = f"no servo of {robot.name} answered on {bus.path} at {bus.baudrate} baud"
    configured = bus.baudrate
    for baud in sorted(bus.table.baud_codes.values(), reverse=True):
        if baud == configured or not bus.set_baudrate(baud):
            continue
        if any(bus.ping(i, attempts=1) is not None for i in ids):
            return (f"{base}, but they answer at {baud} baud: set [bus] baudrate = {baud} in "
                    f"{robot.path} (or change the servos' baud rate with the vendor's tool)")
    bus.close()
    for other in protocols():
        if other == robot.bus.protocol:
            continue
        probe = ServoBus(vendor_for(other), bus.path, configured, timeout_ms=bus.port.timeout_ms)
        try:
            probe.open()
            if any(probe.ping(i, attempts=1) is not None for i in ids):
                return (f"{base} with the {robot.bus.protocol} protocol, but {other} servos answer "
                        f"there: is {bus.path} the port of another robot?")
        except (BusError, BusLost):
            pass
        finally:
            probe.close()
    return (f"{base} (other baud rates tried too); check the servos' power and the cable, "
            f"or find them with `dyadbot scan --port {bus.path}`")


def set_return_delay(bus: ServoBus, robot: RobotDescription) -> None:
    """Set robot.toml's Return Delay Time where torque is off (an EEPROM write moves nothing).

    Servos left at a longer delay (torque on) get that delay added to the reply timeout."""
    unit = bus.table.return_delay_unit_us
    want = int(round(robot.bus.return_delay_us / unit))
    longest = want
    for j in robot.joints:
        value, _ = bus.read(j.id, "return_delay", attempts=3)
        if value is None or value == want:
            continue
        torque, _ = bus.read(j.id, "torque_enable", attempts=3)
        if torque == 0 and bus.write_eeprom(j.id, "return_delay", want):
            continue
        longest = max(longest, value)
    bus.port.timeout_ms += len(robot.joints) * (longest - want) * unit / 1000.0
