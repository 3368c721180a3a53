"""Atomic file output: write to a temporary file beside the target, then rename.

A crash, an exception or Ctrl-C while writing never leaves a half-written output file.
`check_writable` proves, before any long work starts, that an output can be written at all.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path

from dyadbot.errors import InputError


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def check_writable(path: str | os.PathLike, what: str = "output", folder: bool = False) -> Path:
    """Refuse (InputError, one line) an output that could not be written: its folder is
    missing or does not take new files (read-only, no permission, a full disk's metadata).
    `folder=True`: `path` is an output folder (it, or the nearest folder above it that exists,
    must take new files). Probes with an unnamed temporary file; nothing is left behind."""
    target = Path(path)
    if folder and target.exists() and not target.is_dir():
        raise InputError(f"{what} {target}: exists and is not a folder; choose another path")
    if not folder and target.is_dir():
        raise InputError(f"{what} {target} is a folder; give a file name")
    probe = target if folder else (target.parent if str(target.parent) else Path("."))
    while folder and not probe.exists() and probe != probe.parent:
        probe = probe.parent if str(probe.parent) else Path(".")
    if probe.exists() and not probe.is_dir():
        raise InputError(f"{what} {target}: {probe} is a file, not a folder; choose another path")
    if not probe.is_dir():
        raise InputError(f"{what} {target}: folder {probe} does not exist; create it first")
    try:
        with tempfile.TemporaryFile(dir=probe):
            pass
    except OSError as e:
        raise InputError(f"{what} {target}: cannot write into folder {probe} ({e.strerror or e}); "
                         "choose a folder you can write to") from None
    return target


@contextlib.contextmanager
def atomic_dir(target: str | os.PathLike) -> Iterator[Path]:
    """Yield a fresh hidden folder beside `target` to fill; on success it replaces `target`
    (an existing folder is moved aside first, then removed), on failure it is removed.

    The folder gets the usual mode (umask applied; mkdtemp alone gives 0700)."""
    t = Path(target)
    parent = t.parent if str(t.parent) else Path(".")
    try:
        tmp = Path(tempfile.mkdtemp(prefix=f".{t.name}.", suffix=".partial", dir=parent))
    except OSError as e:
        raise InputError(f"{t}: cannot write into folder {parent} ({e.strerror or e}); "
                         "choose a folder you can write to") from None
    try:
        os.chmod(tmp, 0o777 & ~_umask())
        yield tmp
        if t.exists():
            old = t.with_name(f".{t.name}.old")
            shutil.rmtree(old, ignore_errors=True)
            t.rename(old)
            tmp.rename(t)
            shutil.rmtree(old, ignore_errors=True)
        else:
            tmp.rename(t)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


@contextlib.contextmanager
def atomic_output(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary path to write; on success it replaces `path`, on failure it is removed.

    The temporary file keeps the target's suffix so that writers which pick a format by
    extension (imageio, matplotlib, numpy) behave as they would for the real name.
    """
    target = Path(path)
    parent = target.parent if str(target.parent) else Path(".")
    if not parent.is_dir():
        raise InputError(f"{target}: folder {parent} does not exist; create it or choose another -o path")
    try:
        fd, tmp_name = tempfile.mkstemp(prefix=f".{target.name}.", suffix=f".partial{target.suffix}", dir=parent)
    except OSError as e:
        raise InputError(f"{target}: cannot write into folder {parent} ({e.strerror or e}); "
                         "choose a folder you can write to") from None
    os.close(fd)
    tmp = Path(tmp_name)
    os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0600; give the file the usual permissions
    try:
        yield tmp
        os.replace(tmp, target)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()
        raise
