"""Rewrite a model directory's graphs to run faster with the same numbers, in place.

    python scripts/rewrite_graphs.py MODEL_DIR

For model directories exported before `dyadbot export` did this itself (the shipped
default model was rewritten with it): int8 ConvInteger nodes become im2col + MatMulInteger,
the transformer step graphs carry their KV cache per layer (`dyadbot.training.graph_rewrites`).
Each rewritten graph is checked bit-identical to the old one on random calls before it
replaces it; the manifest's descriptions of the step graphs' inputs and outputs follow.
Needs the `onnx` package (the `train` extra). Running it again changes nothing.
"""

from __future__ import annotations

import sys
from pathlib import Path

from dyadbot.training.graph_rewrites import rewrite_model_dir


def main() -> int:
    if len(sys.argv) != 2:
        print(__doc__.strip().splitlines()[2].strip(), file=sys.stderr)
        return 2
    done = rewrite_model_dir(Path(sys.argv[1]))
    print(f"{sys.argv[1]}: " + (f"rewrote {', '.join(done)}" if done else "nothing to rewrite"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
