"""Typed reading of one robot.toml table: errors name the field, unknown keys are refused."""

from __future__ import annotations

import math

from dyadbot.errors import RobotDescriptionError


class Table:
    """Read typed fields from a TOML table, with errors naming the field and unknown keys."""

    def __init__(self, data: object, where: str):
        if not isinstance(data, dict):
            raise RobotDescriptionError(f"{where} must be a table")
        self.data, self.where, self.used = data, where, set()

    def get(self, key: str, kind: type, default=...):
        self.used.add(key)
        if key not in self.data:
            if default is ...:
                raise RobotDescriptionError(f"{self.where}: missing '{key}'")
            return default
        v = self.data[key]
        if kind is float and isinstance(v, int) and not isinstance(v, bool):
            v = float(v)
        if not isinstance(v, kind) or (kind in (int, float) and isinstance(v, bool)):
            raise RobotDescriptionError(
                f"{self.where}: '{key}' must be {kind.__name__}, got {type(v).__name__} {v!r}"
            )
        if kind is float and not math.isfinite(v):
            raise RobotDescriptionError(f"{self.where}: '{key}' must be finite, got {v}")
        return v

    def positive(self, key: str, kind: type = float, default=...):
        v = self.get(key, kind, default)
        if v <= 0:
            raise RobotDescriptionError(f"{self.where}: '{key}' must be > 0, got {v}")
        return v

    def done(self) -> None:
        extra = sorted(set(self.data) - self.used)
        if extra:
            raise RobotDescriptionError(f"{self.where}: unknown key(s) {', '.join(extra)} (typo?)")
