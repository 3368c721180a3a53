"""How close live motion is to offline `dyadbot generate` for the same audio and seed.

Both from the same recording (default: the bundled example conversation) and seed: offline
with the generator's `generate`, live with `LiveGenerator` (the causal engine; its frames do
not depend on how audio arrives, so pushing the file in 10 ms blocks gives what
`dyadbot live` streams). Both retargeted offline to the two robots, so only the generator
differs. Reference: offline with another seed (two samples of the same model).

    .venv/bin/python bench/live_vs_offline.py [--input FILE] [--seed 0] [--model DIR]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from dyadbot.audio import load_audio  # noqa: E402
from dyadbot.generator import (  # noqa: E402
    GenerationSettings,
    SamplingSettings,
    generate,
    load_conversation,
    load_model,
)
from dyadbot.generator.assemble import to_motion  # noqa: E402
from dyadbot.live.generator import LiveGenerator  # noqa: E402
from dyadbot.robot import load_robot  # noqa: E402
from retarget import retarget_motion  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--input", default=str(ROOT / "dyadbot/examples/conversation.wav"))
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--temperature", type=float, default=1.0)
    ap.add_argument("--model", default=str(ROOT / "dyadbot/models/live"))
    a = ap.parse_args()
    model = load_model(a.model)
    settings = GenerationSettings(SamplingSettings(a.temperature, seed=a.seed))
    off = generate(model, load_conversation(a.input), settings)
    other = generate(model, load_conversation(a.input), GenerationSettings(SamplingSettings(a.temperature, seed=a.seed + 1)))
    y, sr = load_audio(a.input, sr=None, channel="all")
    g = LiveGenerator(model, settings, sr=sr, channels=y.shape[0])
    wins = []
    for i in range(0, y.shape[1], sr // 100):
        wins += g.push(y[:, i:i + sr // 100].astype(np.float32))[0]
    wins += g.finish()
    feats = np.concatenate([w.features for w in wins], axis=1)
    speaking = np.concatenate([w.speaking for w in wins], axis=1)
    live = to_motion(feats, speaking, g.engine.spans, off.names, model.fps, "live")
    live_speaker = np.concatenate([w.speaker for w in wins])
    robots = [load_robot("desk-dxl"), load_robot("desk-sts")]
    t_off, _ = retarget_motion(off, robots)
    t_live, _ = retarget_motion(live, robots)
    t_other, _ = retarget_motion(other, robots)
    n = min(off.poses.shape[1], live.poses.shape[1])
    print(f"{a.input}: {n / model.fps:.1f} s, seed {a.seed}")
    print(f"speaking flags agree on {np.mean(off.speaking[:, :n] == live.speaking[:, :n]):.1%} of frames")
    # offline's speaker per frame from its flags is not stored; compare who is flagged alone
    for name, a_, b_, c_ in zip(robots, t_off.tracks, t_live.tracks, t_other.tracks, strict=True):
        m = min(len(a_.positions), len(b_.positions), len(c_.positions))
        d_live = np.abs(a_.positions[:m] - b_.positions[:m])
        d_other = np.abs(a_.positions[:m] - c_.positions[:m])
        corr = [np.corrcoef(a_.positions[:m, k], b_.positions[:m, k])[0, 1]
                for k in range(a_.positions.shape[1]) if a_.positions[:m, k].std() > 1e-3]
        corr_o = [np.corrcoef(a_.positions[:m, k], c_.positions[:m, k])[0, 1]
                  for k in range(a_.positions.shape[1]) if a_.positions[:m, k].std() > 1e-3]
        print(f"{name.name}: live vs offline mean |Δ| {d_live.mean():.3f} rad (p95 {np.percentile(d_live, 95):.3f}), "
              f"median joint correlation {np.median(corr):.2f}; offline seed+1 vs seed: mean |Δ| "
              f"{d_other.mean():.3f} rad, correlation {np.median(corr_o):.2f}")
    pose = np.abs(off.poses[:, :n] - live.poses[:, :n])
    print(f"SMPL-X poses: mean |Δ| {pose.mean():.4f} rad live vs offline, "
          f"{np.abs(off.poses[:, :n] - other.poses[:, :n]).mean():.4f} rad between seeds")
    print(f"live speaker role changes at frames {np.flatnonzero(np.diff(live_speaker)) + 1}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
