"""The generator caps BLAS threads only while it runs: a user's process keeps its pools."""

from __future__ import annotations

import threading
from pathlib import Path

import numpy as np
import pytest
from threadpoolctl import threadpool_info, threadpool_limits

from dyadbot.blas_threads import capped

DEFAULT_MODEL = Path(__file__).resolve().parents[1] / "dyadbot" / "models" / "default"


def _blas_threads() -> list[int]:
    return [p["num_threads"] for p in threadpool_info() if p["user_api"] == "blas"]


@pytest.fixture
def two_threads():
    with threadpool_limits(limits=2):
        yield _blas_threads()


def test_cap_applies_inside_and_is_undone(two_threads):
    with capped(1):
        assert set(_blas_threads()) == {1}
    assert _blas_threads() == two_threads


def test_overlapping_caps_from_two_threads_restore_the_pools(two_threads):
    inside, leave = threading.Event(), threading.Event()

    def other():
        with capped(1):
            inside.set()
            leave.wait(5)

    th = threading.Thread(target=other)
    th.start()
    inside.wait(5)
    with capped(1), capped(1):  # entered after, left before the other thread's cap
        pass
    leave.set()
    th.join(5)
    assert _blas_threads() == two_threads


def test_cap_is_undone_when_the_body_raises(two_threads):
    with pytest.raises(ZeroDivisionError), capped(1):
        raise ZeroDivisionError
    assert _blas_threads() == two_threads


@pytest.mark.skipif(not (DEFAULT_MODEL / "manifest.json").is_file(), reason="no shipped model")
def test_loading_and_running_the_model_leaves_the_pools_alone():
    import scipy.linalg  # noqa: F401  (loads scipy's own BLAS before the pools are read)

    from dyadbot.generator import GenerationSettings, load_model
    from dyadbot.generator.engine import Engine

    with threadpool_limits(limits=2):
        before = _blas_threads()
        model = load_model(DEFAULT_MODEL, threads=1)
        assert _blas_threads() == before
        engine = Engine(model, GenerationSettings())
        n = model.window * 4
        x = np.zeros((2, n, model.stats.mean.size), np.float32)
        flags = np.zeros((2, n), bool)
        flags[0] = True
        engine.push(x, flags)
        engine.finish()
        assert _blas_threads() == before
