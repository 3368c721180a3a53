"""Generated speaker against the real BEAT2 talker, part by part (issue: lively, no jitter).

    python bench/liveliness_beat2.py [--model DIR ...] [--seeds 3] [--temperature 1] [--top-k 0] [--listener-scale S]
                                     [--smooth SIGMA] [--style-from WAV [--style-guidance G] [--style-strength A]]

Generates both people's motion from the real BEAT2 recording in ../shared/data/beat2_scott
(mono: A talks, B listens) with each model and sampling seed, and prints, for person A's
speaking frames against the real motion of the same clip, the pose std ratio and the
jitter ratio (speed/std generated over speed/std real) of every part (`dyadbot.liveliness`),
with the median over the upper-body parts. DESIGN.md's target: std ratio median >= 0.5 and
none below 0.3 (neck+head, collars+shoulders, elbows, wrists); jitter ratio <= 1.3.
The BEAT2 clip is never part of the project; without it this prints one line and exits 2.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
CLIP = REPO.parent / "shared" / "data" / "beat2_scott" / "2_scott_0_1_1"
UPPER = ("neck+head", "collars+shoulders", "elbows", "wrists")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", action="append", help="model folder (repeatable; default: the shipped one)")
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--temperature", type=float, default=1.0)
    ap.add_argument("--top-k", type=int, default=0)
    ap.add_argument("--listener-scale", type=float, default=None,
                    help="the listener's streams at temperature × S (default: the generator's)")
    ap.add_argument("--smooth", type=float, default=None,
                    help="output smoothing sigma in frames (default: the engine's own, 2; 0 = off)")
    ap.add_argument("--style-from", metavar="WAV", help="an emotion edit: the style of this recording")
    ap.add_argument("--style-guidance", type=float, default=1.0,
                    help="how far the edit pushes towards that style (default 1)")
    ap.add_argument("--style-strength", type=float, default=1.0,
                    help="how far the edit moves the style input itself (default 1)")
    args = ap.parse_args()
    if not CLIP.with_suffix(".npz").is_file():
        print(f"error: {CLIP}.npz is absent (the real BEAT2 clip in ../shared/data)", file=sys.stderr)
        return 2
    from dyadbot.generator import (
        GenerationSettings,
        SamplingSettings,
        generate,
        load_conversation,
        load_model,
        style_vector,
    )
    from dyadbot.importers import load_motion
    from dyadbot.liveliness import PARTS, pooled_liveliness, ratio

    real = load_motion(CLIP.with_suffix(".npz"))
    ref = pooled_liveliness([(real.poses[0], real.fps, None)])
    conv = load_conversation(CLIP.with_suffix(".wav"))
    for folder in args.model or [str(REPO / "dyadbot" / "models" / "default")]:
        model = load_model(folder)
        style = style_vector(model, args.style_from) if args.style_from else None
        rows = []
        for seed in range(args.seeds):
            sampling = SamplingSettings(args.temperature, args.top_k, seed)
            if args.listener_scale is not None:
                sampling = dataclasses.replace(sampling, listener_scale=args.listener_scale)
            s = GenerationSettings(sampling,
                                   smooth_sigma=args.smooth, style=style,
                                   style_guidance=args.style_guidance if args.style_from else 1.0,
                                   style_strength=args.style_strength)
            m = generate(model, conv, s)
            n = min(m.poses.shape[1], real.poses.shape[1])
            got = pooled_liveliness([(np.asarray(m.poses[0, :n]), m.fps, np.asarray(m.speaking[0, :n]))])
            rows.append(ratio(got, ref))
        smooth = "default" if args.smooth is None else f"{args.smooth:g}"
        print(f"{folder}  (temperature {args.temperature:g}, top-k {args.top_k}, listener scale "
              f"{'default' if args.listener_scale is None else f'{args.listener_scale:g}'}, smoothing "
              f"{smooth}, {args.seeds} seeds; "
              + (f"style from {args.style_from}, guidance {args.style_guidance:g}, "
                 f"strength {args.style_strength:g}; "
                 if args.style_from else "") +
              "mean over seeds, min-max in brackets)")
        print(f"  {'part':18s} {'std ratio':>20s} {'jitter ratio':>20s}")
        for part in PARTS:
            sr = np.array([r[part].std_ratio for r in rows])
            jr = np.array([r[part].jitter_ratio for r in rows])
            print(f"  {part:18s} {sr.mean():6.2f} ({sr.min():.2f}-{sr.max():.2f})    "
                  f"{jr.mean():6.2f} ({jr.min():.2f}-{jr.max():.2f})")
        med = [np.median([r[p].std_ratio for p in UPPER]) for r in rows]
        worst = [min(r[p].std_ratio for p in UPPER) for r in rows]
        jit = [max(r[p].jitter_ratio for p in UPPER) for r in rows]
        print(f"  upper body: std ratio median {np.mean(med):.2f} (target >= 0.5), lowest part "
              f"{np.mean(worst):.2f} (>= 0.3), highest jitter ratio {np.mean(jit):.2f} (<= 1.3)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
