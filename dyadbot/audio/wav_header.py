"""How much of a WAV file's declared sample data is actually there.

A recording cut short (a crash, a partial copy) keeps a header that promises more data than
the file holds; decoders then quietly return what is left. `missing_bytes` walks the RIFF
chunks and compares the `data` chunk's declared size with the bytes that follow it.
"""

from __future__ import annotations

import struct
from pathlib import Path

UNKNOWN_SIZES = (0, 0xFFFFFFFF)  # streaming writers leave the size open
MAX_CHUNKS = 64  # header chunks looked at before giving up


def missing_bytes(path: str | Path) -> int:
    """Bytes of sample data the WAV header declares but the file lacks (0 when complete,
    not a RIFF/WAVE file, or of unknown length)."""
    p = Path(path)
    size = p.stat().st_size
    with open(p, "rb") as f:
        head = f.read(12)
        if len(head) < 12 or head[:4] != b"RIFF" or head[8:12] != b"WAVE":
            return 0
        offset = 12
        for _ in range(MAX_CHUNKS):
            f.seek(offset)
            chunk = f.read(8)
            if len(chunk) < 8:
                return 0
            cid, length = chunk[:4], struct.unpack("<I", chunk[4:])[0]
            if cid == b"data":
                if length in UNKNOWN_SIZES:
                    return 0
                return max(0, length - (size - offset - 8))
            offset += 8 + length + (length & 1)
    return 0
