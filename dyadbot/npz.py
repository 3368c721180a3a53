"""Reading and writing `.npz` archives safely: no pickles in, reproducible bytes out.

`read_npz` never unpickles (motion files come from strangers) and turns every failure into
the caller's error class with one actionable line. `write_npz` writes atomically, with fixed
zip timestamps so the same arrays always give the same bytes (a seeded corpus is then
byte-identical run to run).
"""

from __future__ import annotations

import io
import zipfile
from pathlib import Path

import numpy as np

from dyadbot import limits
from dyadbot.array_headers import EMPTY_ZIP, NPY_MAGIC, ZIP_MAGIC, check_npz_archive
from dyadbot.atomic import atomic_output

_ZIP_TIME = (1980, 1, 1, 0, 0, 0)


def write_npz(path: str | Path, arrays: dict[str, np.ndarray]) -> None:
    """Write named arrays as a compressed .npz, atomically and reproducibly."""
    with atomic_output(path) as tmp, zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as zf:
        for key, arr in arrays.items():
            buf = io.BytesIO()
            np.lib.format.write_array(buf, np.asanyarray(arr), allow_pickle=False)
            info = zipfile.ZipInfo(f"{key}.npy", date_time=_ZIP_TIME)
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = 0o644 << 16
            zf.writestr(info, buf.getvalue())


def read_npz(path: str | Path, error: type[Exception]) -> dict[str, np.ndarray]:
    """Load every array of an .npz without pickles, turning every failure into `error`.

    The zip directory and every member's npy header are checked against the caps of
    `dyadbot.limits` before anything is unpacked."""
    p = Path(path)
    if p.is_dir():
        raise error(f"{p}: is a folder, not a file; give the path of an .npz file")
    if not p.is_file():
        raise error(f"{p}: file not found; check the path")
    size = p.stat().st_size
    if size == 0:
        raise error(f"{p}: file is empty; re-export it")
    limits.check_total_bytes(size, "the file", str(p), error)
    with open(p, "rb") as f:
        head = f.read(len(NPY_MAGIC))
    if head == NPY_MAGIC:
        raise error(f"{p}: holds a single array (.npy data), not an .npz archive of named arrays")
    if head[:4] not in (ZIP_MAGIC, EMPTY_ZIP):
        raise error(f"{p}: not a valid .npz file (it is not a zip archive); the file is damaged "
                    "or in another format, re-export it")
    try:
        with zipfile.ZipFile(p) as zf:
            check_npz_archive(zf, str(p), error)
        with np.load(p, allow_pickle=False) as z:
            return {k: z[k] for k in z.files}
    except ValueError as e:
        if "allow_pickle" in str(e) or "pickled" in str(e):
            raise error(f"{p}: contains pickled Python objects, which dyadbot never loads; "
                        "re-save the arrays as plain numbers or strings") from None
        raise error(f"{p}: not a readable .npz file ({e}); re-export it") from None
    except (OSError, EOFError, zipfile.BadZipFile, KeyError, NotImplementedError, RuntimeError) as e:
        raise error(f"{p}: not a readable .npz file ({type(e).__name__}: {e}); the file may be truncated") from None
