"""Atomic file output: write to a temporary file beside the target, then rename.

A crash, an exception or Ctrl-C while writing never leaves a half-written output file.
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


@contextlib.contextmanager
def atomic_dir(target: str | os.PathLike) -> Iterator[Path]:
    """Yield a fresh hidden folder beside `target` to fill; on success it replaces `target`
    (an existing folder is moved aside first, then removed), on failure it is removed.

    The folder gets the usual mode (umask applied; mkdtemp alone gives 0700)."""
    t = Path(target)
    parent = t.parent if str(t.parent) else Path(".")
    tmp = Path(tempfile.mkdtemp(prefix=f".{t.name}.", suffix=".partial", dir=parent))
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
    fd, tmp_name = tempfile.mkstemp(prefix=f".{target.name}.", suffix=f".partial{target.suffix}", dir=parent)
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
