"""Caps on how much work and memory one input file may ask for, checked before allocating.

A small file can declare a huge array (an npy header, a zip member, a pickled tensor's
size) or a frame rate that turns a few frames into hours of samples. Every reader checks
what a file *declares* against these caps first, so a bad file is refused in milliseconds
with one line instead of exhausting the machine.

Each cap is a named constant here; an environment variable `DYADBOT_<NAME>` (for example
`DYADBOT_MAX_ARRAY_BYTES=2147483648`) overrides it for one run. The table is in
docs/motion-formats.md, "Size and rate caps".
"""

from __future__ import annotations

import math
import os

from dyadbot.errors import InputError

MIN_FPS = 1.0  # frames per second of a motion or trajectory
MAX_FPS = 1000.0
MAX_DURATION_S = 3600.0  # seconds of motion, trajectory or audio in one file
MAX_FRAMES = 500_000  # frames of one motion / samples of one trajectory
MAX_ARRAY_BYTES = 512 * 2**20  # bytes of any one array a file declares (npy, zip member, tensor)
MAX_FILE_BYTES = 2**30  # bytes of an input file, and of all members of an archive unpacked
MIN_SAMPLE_RATE = 4000  # Hz, audio
MAX_SAMPLE_RATE = 384_000

DEFAULTS: dict[str, float] = {
    "MIN_FPS": MIN_FPS, "MAX_FPS": MAX_FPS, "MAX_DURATION_S": MAX_DURATION_S,
    "MAX_FRAMES": MAX_FRAMES, "MAX_ARRAY_BYTES": MAX_ARRAY_BYTES, "MAX_FILE_BYTES": MAX_FILE_BYTES,
    "MIN_SAMPLE_RATE": MIN_SAMPLE_RATE, "MAX_SAMPLE_RATE": MAX_SAMPLE_RATE,
}  # fmt: skip


def env_name(name: str) -> str:
    return f"DYADBOT_{name}"


def cap(name: str) -> float:
    """The cap `name` (a key of DEFAULTS), or its `DYADBOT_<NAME>` override."""
    raw = os.environ.get(env_name(name))
    if raw is None or not raw.strip():
        return DEFAULTS[name]
    try:
        value = float(raw)
    except ValueError:
        value = math.nan
    if not math.isfinite(value) or value <= 0:
        raise InputError(f"{env_name(name)}={raw!r} is not a positive number; unset it or give one")
    return value


def _at(where: str) -> str:
    return f"{where}: " if where else ""


def _hint(*names: str) -> str:
    return "set " + " / ".join(env_name(n) for n in names) + " to change the cap"


def human_bytes(n: float) -> str:
    for unit, size in (("GiB", 2**30), ("MiB", 2**20), ("KiB", 2**10)):
        if n >= size:
            return f"{n / size:.1f} {unit}"
    return f"{int(n)} bytes"


def check_fps(fps: float, where: str, error: type[InputError], fix: str = "",
              what: str = "frame rate") -> float:
    """`fps` as a float within MIN_FPS..MAX_FPS, else `error` naming `where` and `what`."""
    lo, hi = cap("MIN_FPS"), cap("MAX_FPS")
    try:
        value = float(fps)
    except (TypeError, ValueError):
        value = math.nan
    if not (math.isfinite(value) and lo <= value <= hi):
        shown = f"{value:g}" if not math.isnan(value) else repr(fps)
        raise error(f"{_at(where)}{what} {shown} fps is outside {lo:g}..{hi:g} fps; "
                    f"{fix or 'fix the rate in the file'} ({_hint('MIN_FPS', 'MAX_FPS')})")
    return value


def check_length(n_frames: int, fps: float, where: str, error: type[InputError],
                 what: str = "frames") -> None:
    """At most MAX_FRAMES frames and MAX_DURATION_S seconds at `fps`."""
    most = cap("MAX_FRAMES")
    if n_frames > most:
        raise error(f"{_at(where)}{n_frames} {what} is more than the cap of {most:g}; split it "
                    f"into shorter files ({_hint('MAX_FRAMES')})")
    check_duration(n_frames / fps, where, error)


def check_duration(seconds: float, where: str, error: type[InputError], what: str = "lasts") -> None:
    longest = cap("MAX_DURATION_S")
    if not seconds <= longest:
        raise error(f"{_at(where)}{what} {seconds:.6g} s, more than the cap of {longest:g} s; split it "
                    f"into shorter files ({_hint('MAX_DURATION_S')})")


def check_bytes(nbytes: float, what: str, where: str, error: type[InputError]) -> None:
    """One declared array (or member) of `nbytes` must fit MAX_ARRAY_BYTES."""
    most = cap("MAX_ARRAY_BYTES")
    if nbytes > most:
        raise error(f"{_at(where)}{what} declares {human_bytes(nbytes)}, more than the cap of "
                    f"{human_bytes(most)}; the file is damaged or crafted ({_hint('MAX_ARRAY_BYTES')})")


def check_total_bytes(nbytes: float, what: str, where: str, error: type[InputError]) -> None:
    """A whole file (or an archive unpacked) of `nbytes` must fit MAX_FILE_BYTES."""
    most = cap("MAX_FILE_BYTES")
    if nbytes > most:
        raise error(f"{_at(where)}{what} is {human_bytes(nbytes)}, more than the cap of "
                    f"{human_bytes(most)} ({_hint('MAX_FILE_BYTES')})")


def check_sample_rate(rate: float, where: str, error: type[InputError]) -> None:
    lo, hi = cap("MIN_SAMPLE_RATE"), cap("MAX_SAMPLE_RATE")
    if not lo <= rate <= hi:
        raise error(f"{_at(where)}sample rate {rate:g} Hz is outside {lo:g}..{hi:g} Hz; the header is "
                    f"damaged, or re-export the recording ({_hint('MIN_SAMPLE_RATE', 'MAX_SAMPLE_RATE')})")


def array_nbytes(shape: tuple, itemsize: int) -> int:
    """Bytes of an array of `shape` (exact integer arithmetic: no overflow)."""
    return math.prod(int(n) for n in shape) * int(itemsize)
