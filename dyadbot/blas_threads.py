"""Cap the BLAS/OpenMP thread pools for the length of a call, then put them back.

The generator runs many small matrix products per step; on a busy 2-core machine a
multi-threaded BLAS made a streaming push 3–4 times slower (docs/generator.md). Capping the
pools for good (threadpoolctl's plain call) would change every later numpy product in the
user's process, so the cap is a context: entered by the generator's entry points, undone on
the way out. Nested and concurrent entries (live runs its model on a thread of its own)
share one cap: the first entry saves the pools' sizes and the last exit restores them.

The cap is for speed only, never for results: numbers must not depend on it (the mel
projection is sparse for that reason, `dyadbot.audio.spectral.mel_project`). OpenBLAS also
ignores a count set from a non-main thread once the main thread has set one, so a cap
entered from a worker thread may not take.
"""

from __future__ import annotations

import sys
import threading
from collections.abc import Iterator
from contextlib import contextmanager

_lock = threading.Lock()
_depth = 0
_saved = None  # threadpoolctl's restore handle while a cap is in force
_controller = None
_modules_seen = -1  # len(sys.modules) when the pools were last listed


def _pools():
    """threadpoolctl's view of the loaded pools; listed again (≈ 1 ms) only after an import,
    since a BLAS library arrives with a module (scipy.linalg loads its own OpenBLAS)."""
    global _controller, _modules_seen
    if _controller is None or len(sys.modules) != _modules_seen:
        from threadpoolctl import ThreadpoolController

        _controller = ThreadpoolController()
        _modules_seen = len(sys.modules)
    return _controller


@contextmanager
def capped(threads: int) -> Iterator[None]:
    """Run the body with at most `threads` BLAS/OpenMP threads (0 = leave them alone)."""
    global _depth, _saved
    if not threads:
        yield
        return
    with _lock:
        if _depth == 0:
            _saved = _pools().limit(limits=int(threads))
        _depth += 1
    try:
        yield
    finally:
        with _lock:
            _depth -= 1
            if _depth == 0:
                _saved.restore_original_limits()
                _saved = None
