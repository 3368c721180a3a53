"""Generated speakers and listeners against the held-out corpus's people, part by part.

    python bench/liveliness_heldout.py --data HELDOUT_CORPUS [--model DIR ...] [--seeds 2]
                                       [--smooth SIGMA] [--listener-smooth SIGMA]

`bench/liveliness_beat2.py` compares a generated speaker with one real talker; this does the
same for both roles on a held-out synthetic corpus (`dyadbot corpus synth --seed 1000`): every
clip is generated from its audio with each model and sampling seed, and for each role (the
ground truth's speaking flags) it prints the pose std ratio and the jitter ratio (speed/std
generated over speed/std real) of every part (`dyadbot.liveliness`), pooled over the clips.
`--smooth` / `--listener-smooth` set the output smoothing of speaking / listening frames in
frames (default: the generator's, 2.5 and 4).
"""

from __future__ import annotations

import argparse
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", required=True, help="held-out corpus folder")
    ap.add_argument("--model", action="append", help="model folder (repeatable; default: the shipped one)")
    ap.add_argument("--seeds", type=int, default=2)
    ap.add_argument("--smooth", type=float, default=None, help="smoothing sigma of speaking frames")
    ap.add_argument("--listener-smooth", type=float, default=None, help="smoothing sigma of listening frames")
    args = ap.parse_args()
    from dyadbot.generator import (
        GenerationSettings,
        SamplingSettings,
        generate,
        load_conversation,
        load_model,
    )
    from dyadbot.liveliness import PARTS, pooled_liveliness, ratio
    from dyadbot.motion import DyadMotion

    clips = sorted(Path(args.data).glob("clip_*"))
    truths = [DyadMotion.load(d / "motion.npz") for d in clips]
    convs = [load_conversation(d / "audio.wav") for d in clips]

    def pools(motions):
        """Per role, the pooled liveliness of `motions` (the clips in order, repeated per seed)."""
        out, refs = {}, truths * (len(motions) // len(truths))
        for role, want in (("speaker", True), ("listener", False)):
            out[role] = pooled_liveliness([(m.poses[p], m.fps, t.speaking[p] == want)
                                           for m, t in zip(motions, refs, strict=True) for p in range(2)])
        return out

    real = pools(truths)
    for path in args.model or [str(REPO / "dyadbot" / "models" / "default")]:
        model = load_model(path)
        gen = []
        for seed in range(args.seeds):
            s = GenerationSettings(SamplingSettings(seed=seed), smooth_sigma=args.smooth,
                                   listener_smooth_sigma=args.listener_smooth)
            gen += [generate(model, c, s) for c in convs]
        got = pools(gen)
        print(f"{path} on {args.data} ({len(clips)} clips, {args.seeds} seeds; smoothing "
              f"{'default' if args.smooth is None else args.smooth} / "
              f"{'default' if args.listener_smooth is None else args.listener_smooth}): std ratio | jitter ratio")
        for role in ("speaker", "listener"):
            rr = ratio(got[role], real[role])
            print(f"  {role:9s} " + "  ".join(f"{k} {rr[k].std_ratio:.2f}|{rr[k].jitter_ratio:.2f}" for k in PARTS))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
