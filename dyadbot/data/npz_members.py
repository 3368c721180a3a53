"""Read a chosen few arrays of an .npz held in memory, without pickles, checking sizes first.

Seamless participant archives hold two dozen arrays, some of which (newer neural features)
may be object arrays; `dyadbot.npz.read_npz` loads every member and refuses the whole file
for one pickle. Here only the named members are opened: their declared sizes and npy headers
are checked against `dyadbot.limits` before numpy allocates anything.
"""

from __future__ import annotations

import io
import zipfile

import numpy as np

from dyadbot import limits
from dyadbot.array_headers import check_npy_header, read_npy_header
from dyadbot.data.errors import CorruptInput


def array_names(data: bytes, where: str) -> set[str]:
    """The array names of an .npz (members `<name>.npy`)."""
    try:
        with zipfile.ZipFile(io.BytesIO(data)) as zf:
            return {n[:-4] for n in zf.namelist() if n.endswith(".npy")}
    except (zipfile.BadZipFile, OSError, EOFError, ValueError) as e:
        raise CorruptInput(f"{where}: not a readable .npz archive ({type(e).__name__}: {e})") from None


def read_arrays(data: bytes, names: tuple[str, ...], where: str) -> dict[str, np.ndarray]:
    """The arrays `names` (all must exist; check with `array_names` first)."""
    out = {}
    try:
        with zipfile.ZipFile(io.BytesIO(data)) as zf:
            for name in names:
                info = zf.getinfo(f"{name}.npy")
                limits.check_bytes(info.file_size, f"array {name!r}", where, CorruptInput)
                with zf.open(info) as f:
                    shape, dtype = read_npy_header(f, f"{where}: array {name!r}", CorruptInput)
                check_npy_header(shape, dtype, f"array {name!r}", where, CorruptInput,
                                 "this converter reads only plain numeric arrays")
                with zf.open(info) as f:
                    out[name] = np.lib.format.read_array(f, allow_pickle=False)
    except (zipfile.BadZipFile, OSError, EOFError, KeyError, ValueError, RuntimeError) as e:
        raise CorruptInput(f"{where}: array cannot be read ({type(e).__name__}: {e})") from None
    return out
