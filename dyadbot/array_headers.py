"""Check what an `.npy` or `.npz` file declares before numpy allocates anything for it.

An npy header names the shape and dtype of the array that follows, and a zip directory names
each member's unpacked size; numpy trusts both and allocates accordingly. These checks read
only the header and the directory, so a 4 MB file that declares 12 GB is refused at once
(caps in `dyadbot.limits`).
"""

from __future__ import annotations

import zipfile
from typing import IO

import numpy as np

from dyadbot import limits
from dyadbot.errors import InputError

NPY_MAGIC = b"\x93NUMPY"
ZIP_MAGIC = b"PK\x03\x04"
EMPTY_ZIP = b"PK\x05\x06"


def read_npy_header(f: IO[bytes], where: str, error: type[InputError]) -> tuple[tuple, np.dtype]:
    """(shape, dtype) from the header at the start of `f`; `error` when it is not one."""
    try:
        major, _ = np.lib.format.read_magic(f)
        reader = np.lib.format.read_array_header_1_0 if major == 1 else np.lib.format.read_array_header_2_0
        shape, _, dtype = reader(f)
    except (ValueError, EOFError, OSError, SyntaxError, TypeError) as e:
        raise error(f"{where}: not a valid .npy array header ({_one_line(e)}); the file is "
                    "damaged or not numpy data") from None
    return tuple(shape), dtype


def check_npy_header(shape: tuple, dtype: np.dtype, what: str, where: str,
                     error: type[InputError], pickled_fix: str) -> None:
    """Refuse object arrays (pickles) and arrays larger than MAX_ARRAY_BYTES."""
    if dtype.hasobject:
        raise error(f"{where}: {what} holds pickled Python objects, which dyadbot never loads; "
                    f"{pickled_fix}")
    limits.check_bytes(limits.array_nbytes(shape, dtype.itemsize), f"{what} of shape {shape}",
                       where, error)


def check_npz_archive(zf: zipfile.ZipFile, where: str, error: type[InputError]) -> None:
    """Every member's declared size, their total, and every .npy member's header."""
    infos = zf.infolist()
    for info in infos:
        limits.check_bytes(info.file_size, f"member {info.filename!r}", where, error)
    limits.check_total_bytes(sum(i.file_size for i in infos), "the archive unpacked", where, error)
    for info in infos:
        name = info.filename
        if not name.endswith(".npy"):  # numpy hands such members over as bytes (size checked above)
            continue
        try:
            with zf.open(info) as f:
                shape, dtype = read_npy_header(f, f"{where}: member {name!r}", error)
        except (zipfile.BadZipFile, OSError, EOFError, NotImplementedError, RuntimeError) as e:
            raise error(f"{where}: member {name!r} cannot be read ({_one_line(e)}); the file is "
                        "damaged, re-export it") from None
        check_npy_header(shape, dtype, f"array {name!r}", where, error,
                         "re-save the arrays as plain numbers or strings")


def _one_line(e: BaseException) -> str:
    return (" ".join(str(e).split()) or type(e).__name__)[:160]
