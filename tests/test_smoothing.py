"""The generator's output smoother: what a user's robot gets from its windows."""

from __future__ import annotations

import numpy as np
import pytest

from dyadbot.generator.smoothing import WindowSmoother, gaussian_weights


def _run(x: np.ndarray, sizes: list[int], sigma: float = 2.0, cols=(0, 3), listener_sigma=None,
         speaking=None) -> tuple[np.ndarray, list[int]]:
    """Feed (2, T, W) features (and (2, T) speaking flags, default nobody) in windows of
    `sizes` (cycled); return the output and how many frames came back after each push."""
    sm = WindowSmoother(sigma, cols, x.shape[2], listener_sigma)
    speaking = np.zeros(x.shape[:2], bool) if speaking is None else speaking
    out, back, f, k = [], [], 0, 0
    T = x.shape[1]
    while f < T:
        n = min(sizes[k % len(sizes)], T - f)
        sm.push(x[:, f:f + n], speaking[:, f:f + n], np.zeros(n, np.int64))
        got = sm.take(final=False)
        back.append(0 if got is None else got[1].shape[1])
        if got is not None:
            assert got[0] == sum(o.shape[1] for o in out)
            out.append(got[1])
        f, k = f + n, k + 1
    tail = sm.take(final=True)
    if tail is not None:
        out.append(tail[1])
    return np.concatenate(out, axis=1), back


def test_windows_do_not_change_a_byte():
    rng = np.random.default_rng(0)
    x = rng.normal(size=(2, 300, 5)).astype(np.float32)
    a, _ = _run(x, [4])
    b, _ = _run(x, [1, 7, 3, 50, 2])
    c, _ = _run(x, [300])
    assert a.shape == x.shape
    assert a.tobytes() == b.tobytes() == c.tobytes()


def test_fast_jitter_goes_and_a_gesture_stays():
    t = np.arange(600) / 30.0
    gesture = 0.3 * np.sin(2 * np.pi * 1.0 * t)  # a 1 Hz beat
    jitter = 0.05 * np.random.default_rng(1).normal(size=t.size)
    x = np.zeros((2, t.size, 4), np.float32)
    x[:, :, 0] = gesture + jitter
    x[:, :, 3] = gesture + jitter  # outside the smoothed columns (the jaw)
    y, _ = _run(x, [4], cols=(0, 3))
    kept = np.abs(np.fft.rfft(y[0, :, 0]))[20] / np.abs(np.fft.rfft(gesture))[20]
    assert kept > 0.9  # the beat keeps its size
    assert np.std((y[0, :, 0] - gesture)[10:-10]) < 0.5 * np.std(jitter)  # most jitter goes
    assert np.array_equal(y[:, :, 3], x[:, :, 3])  # the jaw is untouched


def test_frames_wait_only_the_hold_and_all_come_out():
    x = np.ones((2, 40, 2), np.float32)
    sm = WindowSmoother(2.0, (0, 2), 2)
    assert sm.hold == 4 and len(gaussian_weights(2.0)) == 9
    _, back = _run(x, [10], sigma=2.0, cols=(0, 2))
    assert back == [6, 10, 10, 10]  # the last 4 come at the end
    y, _ = _run(x, [10], sigma=2.0, cols=(0, 2))
    np.testing.assert_allclose(y, 1.0, rtol=1e-6)  # weights sum to 1, edges repeat


def test_sigma_zero_passes_through():
    x = np.random.default_rng(2).normal(size=(2, 50, 3)).astype(np.float32)
    y, back = _run(x, [5], sigma=0.0)
    assert np.array_equal(x, y) and back == [5] * 10


@pytest.mark.parametrize("sigma", [-1.0, float("nan")])
def test_bad_sigma_is_refused(sigma):
    with pytest.raises(ValueError, match="sigma"):
        WindowSmoother(sigma, (0, 1), 1)
    with pytest.raises(ValueError, match="sigma"):
        WindowSmoother(1.0, (0, 1), 1, listener_sigma=sigma)


def _turns(T: int) -> np.ndarray:
    """Person 0 talks in the first half, person 1 in the second."""
    speaking = np.zeros((2, T), bool)
    speaking[0, : T // 2], speaking[1, T // 2:] = True, True
    return speaking


def _against_one_sigma(x: np.ndarray, sizes: list[int]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """`x` through σ 2.5 with σ 4 for listeners over `_turns`, then through σ 2.5 and σ 4 alone."""
    speaking = _turns(x.shape[1])
    y, _ = _run(x, sizes, sigma=2.5, cols=(0, 1), listener_sigma=4.0, speaking=speaking)
    same, _ = _run(x, sizes, sigma=2.5, cols=(0, 1))
    wide, _ = _run(x, sizes, sigma=4.0, cols=(0, 1))
    return y, same, wide


def test_a_listener_is_smoothed_more_than_a_speaker():
    """Listening frames get the wider Gaussian (the listener's wobble goes), speaking frames
    the speaker's; each person switches with the turns."""
    T = 600
    noise = np.random.default_rng(3).normal(size=(2, T, 1)).astype(np.float32)
    speaking = _turns(T)
    y, same, wide = _against_one_sigma(noise, [4])
    edge = 20  # frames either side of the turn change blend the two
    for p in range(2):
        talk, listen = np.flatnonzero(speaking[p]), np.flatnonzero(~speaking[p])
        talk, listen = talk[(np.abs(talk - T // 2) > edge)], listen[(np.abs(listen - T // 2) > edge)]
        np.testing.assert_allclose(y[p, talk], same[p, talk], atol=1e-6)
        np.testing.assert_allclose(y[p, listen], wide[p, listen], atol=1e-6)
        assert np.std(np.diff(y[p, listen, 0])) < 0.7 * np.std(np.diff(y[p, talk, 0]))


def test_a_turn_change_is_blended_not_a_step():
    """At the turn change each frame lies between the two smoothings, moving from one to the
    other over the listener Gaussian's reach."""
    T = 200
    x = np.random.default_rng(4).normal(size=(2, T, 1)).astype(np.float32)
    y, same, wide = _against_one_sigma(x, [7])
    near = slice(T // 2 - 8, T // 2 + 8)
    lo, hi = np.minimum(same[:, near], wide[:, near]), np.maximum(same[:, near], wide[:, near])
    assert np.all(y[:, near] >= lo - 1e-6) and np.all(y[:, near] <= hi + 1e-6)
    share = (y[0, near, 0] - same[0, near, 0]) / (wide[0, near, 0] - same[0, near, 0])
    assert share[0] < 0.1 and share[-1] > 0.9 and 0.2 < share[8] < 0.8  # person 0 starts listening


def test_two_sigmas_do_not_change_a_byte_between_windowings_and_hold_the_wider():
    x = np.random.default_rng(5).normal(size=(2, 300, 4)).astype(np.float32)
    speaking = _turns(300)
    a, _ = _run(x, [4], sigma=2.5, listener_sigma=4.0, speaking=speaking)
    b, back = _run(x, [1, 9, 3, 40], sigma=2.5, listener_sigma=4.0, speaking=speaking)
    assert a.tobytes() == b.tobytes()
    assert WindowSmoother(2.5, (0, 3), 4, 4.0).hold == 8 == WindowSmoother(4.0, (0, 3), 4, 2.5).hold
    assert back[0] == 0 and sum(back) == 300 - 8  # the last `hold` frames come at the end


def test_the_default_listener_sigma_is_the_speakers():
    x = np.random.default_rng(6).normal(size=(2, 100, 2)).astype(np.float32)
    a, _ = _run(x, [5], sigma=2.0, speaking=_turns(100))
    b, _ = _run(x, [5], sigma=2.0)
    assert a.tobytes() == b.tobytes()
