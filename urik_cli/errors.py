"""One root for every error a user can cause, with where it happened and how to fix it."""

from __future__ import annotations

__all__ = [
    "UrikError",
    "InputError",
    "RobotError",
    "PathFileError",
    "OptionError",
    "OutputError",
    "SafetyError",
    "CalibrationError",
    "EXIT_OK",
    "EXIT_VIOLATION",
    "EXIT_BAD_INPUT",
]

EXIT_OK = 0
EXIT_VIOLATION = 1
EXIT_BAD_INPUT = 2


class UrikError(Exception):
    """Base of all user-facing errors.

    Args:
        what: what is wrong, one sentence.
        where: file, row, column or YAML key path (optional).
        fix: how to fix it (optional).
    """

    exit_code = EXIT_BAD_INPUT

    def __init__(self, what: str, *, where: str | None = None, fix: str | None = None) -> None:
        self.what = what
        self.where = where
        self.fix = fix
        super().__init__(self.render())

    def render(self) -> str:
        head = f"{self.where}: {self.what}" if self.where else self.what
        return f"{head} ({self.fix})" if self.fix else head


class InputError(UrikError):
    """Bad input: exit code 2."""


class RobotError(InputError):
    """Unknown robot, or a robot file that is not UR-like."""


class PathFileError(InputError):
    """A pose-path file (CSV or YAML) that cannot be read as a path."""


class OptionError(InputError):
    """A command-line option out of its domain."""


class CalibrationError(InputError):
    """A calibration file (controller deltas or ROS kinematics YAML) that cannot be used."""


class OutputError(InputError):
    """An output location that cannot be written."""


class SafetyError(UrikError):
    """A trajectory that must not reach a robot (jump, limit, NaN, unreachable): exit code 1."""

    exit_code = EXIT_VIOLATION
