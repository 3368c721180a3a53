"""Exception classes. Every error a user can cause derives from `InputError`.

The CLI prints an `InputError` as one line (what, where, how to fix) and exits with code 2.
Anything else is a bug in dyadbot and keeps its traceback.
"""


class DyadbotError(Exception):
    """Base class of every error dyadbot raises on purpose."""


class InputError(DyadbotError):
    """Bad user input: a file, an argument or a configuration that cannot be used."""


class MotionFormatError(InputError):
    """A motion file is missing, unreadable or does not match the DyadMotion contract."""


class TrajectoryFormatError(InputError):
    """A trajectory file is missing, unreadable or does not match the Trajectory contract."""


class RobotDescriptionError(InputError):
    """A robot.toml or its MJCF is missing or invalid, or a robot name is unknown."""


class RobotExtraMissing(RobotDescriptionError):
    """A robot needs an optional extra of dyadbot (`pip install 'dyadbot[EXTRA]'`) that is
    not installed; the message is one line naming the robot and the command."""


class KinematicsError(RobotDescriptionError):
    """A robot.toml's `[kinematics]` names a stage that does not exist or cannot start."""
