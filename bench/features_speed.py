"""Feature extraction speed as a multiple of real time (target ≥ 100× on 2 cores).

Runs on the real BEAT2 wav when ../shared/data has it, else on a synthetic 60 s signal
(tone bursts, chirps and noise). Reports the first call in a fresh process (imports, numba
and filterbank set-up included), the best of several warm calls, per-feature times, and a
baseline in the same process: librosa.pyin on a 5 s excerpt, the tracker not chosen.

    .venv/bin/python bench/features_speed.py
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
from timing import best_of  # bench/timing.py

BEAT2 = Path(__file__).resolve().parents[2] / "shared" / "data" / "beat2_scott" / "2_scott_0_1_1.wav"
SR = 16000


def synthetic(seconds: float = 60.0) -> np.ndarray:
    rng = np.random.default_rng(0)
    t = np.arange(int(seconds * SR)) / SR
    f0 = 120 + 40 * np.sin(2 * np.pi * 0.3 * t)
    y = 0.3 * np.sin(2 * np.pi * np.cumsum(f0) / SR) * (np.sin(2 * np.pi * 0.7 * t) > -0.2)
    return (y + rng.normal(0, 0.01, t.size)).astype(np.float32)




def main() -> None:
    t0 = time.perf_counter()
    from dyadbot.audio import extract_features, load_audio
    from dyadbot.audio.framing import frame_count, frame_times
    from dyadbot.audio.onset import onset_features
    from dyadbot.audio.pitch import pitch_features
    from dyadbot.audio.spectral import spectral_features
    from dyadbot.audio.text import text_frames
    from dyadbot.audio.transcript import Word

    if BEAT2.is_file():
        y, _ = load_audio(BEAT2, sr=SR)
        what = "BEAT2 2_scott_0_1_1.wav"
    else:
        y, what = synthetic(), "synthetic 60 s signal"
    seconds = y.size / SR
    feats = extract_features(y, SR)
    cold = time.perf_counter() - t0
    n = frame_count(y.size, SR)
    print(f"audio: {what}, {seconds:.2f} s at {SR} Hz → {n} frames at 30 fps, "
          f"{feats.stack().shape[1]} columns")
    print(f"first call in a fresh process (imports, load, JIT set-up): {cold:.2f} s "
          f"= {seconds / cold:.0f}× real time")

    full = best_of(lambda: extract_features(y, SR))
    print(f"all features, warm: {full * 1000:.0f} ms = {seconds / full:.0f}× real time "
          f"(target ≥ 100×)")

    words = [Word(f"w{k % 50}", k * 0.4, k * 0.4 + 0.3) for k in range(int(seconds / 0.4))]
    text_frames(words, n, 30.0, None, 256)  # load the embedding table once
    parts = {
        "mel + MFCC + energy": lambda: spectral_features(y, SR, n, 30.0, 1024, 80, 13, 0.0, 8000.0),
        "log-F0 + voicing (Praat AC)": lambda: pitch_features(y, SR, frame_times(n)),
        "onset strength": lambda: onset_features(y, SR, n, 30.0),
        f"text, {len(words)} words": lambda: text_frames(words, n, 30.0, None, 256),
    }
    for name, fn in parts.items():
        dt = best_of(fn)
        print(f"  {name:30s} {dt * 1000:7.1f} ms  {seconds / dt:7.0f}× real time")

    import librosa

    clip = y[: 5 * SR]
    librosa.pyin(clip[:SR], fmin=75, fmax=600, sr=SR, frame_length=1024, hop_length=160)
    dt = best_of(lambda: librosa.pyin(clip, fmin=75, fmax=600, sr=SR, frame_length=1024,
                                      hop_length=160), repeats=2)
    praat = best_of(lambda: pitch_features(clip, SR, frame_times(150)))
    print(f"baseline librosa.pyin on 5 s: {dt:.2f} s = {5 / dt:.1f}× real time "
          f"(Praat AC on the same 5 s: {praat * 1000:.0f} ms = {5 / praat:.0f}×)")


if __name__ == "__main__":
    main()
