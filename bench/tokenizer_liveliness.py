"""What a model's VQ-VAEs keep of held-out corpus motion, part by part, and of the nods.

    python bench/tokenizer_liveliness.py --model DIR --data HELDOUT_CORPUS

Every clip of the held-out corpus (`dyadbot corpus synth --seed 1000 ...`) goes through the
model's tokenizers (`dyadbot.evaluation.ceiling.vq_round_trip`: speaker frames through the
speaker VQ-VAEs, the others through the listener ones), and this prints, per role, the pose
std ratio and the jitter ratio (speed/std) of the round trip against the input for every
part (`dyadbot.liveliness`), then the size kept of the listeners' phrase-end nods (head pitch
at the nod against the mean 0.4 s either side; issue target: >= 80 %).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", required=True)
    ap.add_argument("--data", required=True, help="held-out corpus folder")
    args = ap.parse_args()
    from dyadbot.corpus import read_events
    from dyadbot.corpus.calibration import head_angles
    from dyadbot.evaluation.ceiling import vq_round_trip
    from dyadbot.generator import load_model
    from dyadbot.liveliness import PARTS, pooled_liveliness, ratio
    from dyadbot.motion import DyadMotion

    model = load_model(args.model)
    ins: dict[str, list] = {"speaker": [], "listener": []}
    outs: dict[str, list] = {"speaker": [], "listener": []}
    nods = []
    for d in sorted(Path(args.data).glob("clip_*")):
        m = DyadMotion.load(d / "motion.npz")
        events = read_events(d / "events.csv")
        r = vq_round_trip(model, m, m.speaking)
        for p in range(m.n_people):
            for role, mask in (("speaker", m.speaking[p]), ("listener", ~m.speaking[p])):
                ins[role].append((np.asarray(m.poses[p]), m.fps, mask))
                outs[role].append((np.asarray(r.poses[p]), m.fps, mask))
            a, b = head_angles(np.asarray(m.poses[p]))[:, 0], head_angles(np.asarray(r.poses[p]))[:, 0]
            edge = int(round(0.4 * m.fps))
            for e in events:
                f = int(round(e.time * m.fps))
                if e.kind == "nod" and e.person == p and e.rule == "phrase_end_nod" and edge <= f < a.size - edge:
                    nods.append((a[f] - 0.5 * (a[f - edge] + a[f + edge]), b[f] - 0.5 * (b[f - edge] + b[f + edge])))
    print(f"{args.model} on {args.data}: std ratio | jitter ratio, round trip / input")
    for role in ins:
        rr = ratio(pooled_liveliness(outs[role]), pooled_liveliness(ins[role]))
        print(f"  {role:9s} " + "  ".join(f"{k} {rr[k].std_ratio:.2f}|{rr[k].jitter_ratio:.2f}" for k in PARTS))
    n = np.array(nods)
    print(f"  listener phrase-end nods: {n[:, 1].mean():.3f} rad kept of {n[:, 0].mean():.3f} "
          f"({n[:, 1].mean() / n[:, 0].mean():.2f}, n = {len(n)})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
