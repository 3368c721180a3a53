"""The listener's head around the speaker's phrase ends: a nod, a lowered head, or nothing.

    python bench/nod_response.py --data HELDOUT_CORPUS [--model DIR[@S] ...] [--seeds N]

`dyadbot evaluate`'s nod columns count detected nods (a rate and a lift); this shows their
shape. For every phrase end of a held-out corpus clip (`events.csv`) at which the other person
listens, it takes that listener's head-down pitch (`evaluation.features.nod_signal`) from 0.5 s
before to 1 s after, minus its mean over the 0.5 s before, and averages over all phrase ends:
the ground truth, then each model (`@S`: the listener's streams at S times the temperature,
as `generate --listener-scale`; default the generator's). A real nod is a dip that peaks near
0.3 s and comes back; a head that sinks and stays has a peak but no return. Printed per row:
the mean curve every 0.1 s, its peak and when, and how much of the peak is left at +1 s.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

FPS = 30
BEFORE, AFTER = 15, 30  # frames around the phrase end


def _model_arg(text: str) -> tuple[str, float | None]:
    path, _, scale = text.partition("@")
    return path, (float(scale) if scale else None)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", required=True, help="held-out corpus folder (clips with events.csv)")
    ap.add_argument("--model", action="append", default=[], type=_model_arg,
                    help="model folder, optionally @listener-scale (repeatable; default: the shipped one)")
    ap.add_argument("--seeds", type=int, default=2, help="sampling seeds per model")
    args = ap.parse_args()
    from dyadbot.corpus import read_events
    from dyadbot.evaluation.features import nod_signal
    from dyadbot.generator import (
        GenerationSettings,
        SamplingSettings,
        generate,
        load_conversation,
        load_model,
    )
    from dyadbot.generator.sampling import DEFAULT_LISTENER_SCALE
    from dyadbot.motion import DyadMotion

    specs = args.model or [(str(Path(__file__).resolve().parents[1] / "dyadbot" / "models" / "default"), None)]
    models = [(f"{p}@{s if s is not None else DEFAULT_LISTENER_SCALE:g}", load_model(p),
               DEFAULT_LISTENER_SCALE if s is None else s) for p, s in specs]
    windows: dict[str, list[np.ndarray]] = {"ground truth": []} | {label: [] for label, _, _ in models}
    lags = np.arange(-BEFORE, AFTER + 1)
    for d in sorted(Path(args.data).glob("clip_*")):
        truth = DyadMotion.load(d / "motion.npz")
        ends = [(e.person, e.time) for e in read_events(d / "events.csv") if e.kind == "phrase_end"]
        conv = load_conversation(d / "audio.wav")
        runs = [("ground truth", truth)]
        for label, model, scale in models:
            for seed in range(args.seeds):
                runs.append((label, generate(model, conv, GenerationSettings(
                    SamplingSettings(seed=seed, listener_scale=scale)))))
        for label, motion in runs:
            for speaker, t in ends:
                listener, f = 1 - speaker, int(round(t * FPS))
                if f - BEFORE < 0 or f + AFTER >= motion.n_frames or truth.speaking[listener][f]:
                    continue
                w = nod_signal(np.asarray(motion.poses[listener]))[f + lags]
                windows[label].append(w - w[:BEFORE].mean())
    every = slice(0, None, 3)
    w = max(len(label) for label in windows)
    print(f"{args.data}: the listener's head-down pitch (rad) around the speaker's phrase ends")
    print(f"  {'lag (s)':{w}s} " + " ".join(f"{x / FPS:6.2f}" for x in lags[every]))
    for label, rows in windows.items():
        if not rows:
            print(f"  {label}: no phrase end with a listener")
            continue
        mean = np.mean(rows, axis=0)
        k = int(mean.argmax())
        kept = mean[-1] / mean[k] if mean[k] > 0 else float("nan")
        print(f"  {label:{w}s} " + " ".join(f"{x:6.3f}" for x in mean[every]))
        print(f"  {'':{w}s} peak {mean[k]:.3f} rad at {lags[k] / FPS:.2f} s, {kept:.0%} of it left at "
              f"+{AFTER / FPS:.0f} s (n = {len(rows)})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
