"""Rewrite a model directory's transformer step graphs to carry the KV cache per layer.

    python scripts/split_step_cache.py MODEL_DIR

For model directories exported before `dyadbot export` did this itself (the shipped
default model was converted with it). Each rewritten graph is checked bit-identical to the
stacked one on random calls before it replaces it (`dyadbot.training.step_cache`); the
manifest's descriptions of its inputs and outputs are updated. Needs the `onnx` package
(the `train` extra). Running it again changes nothing.
"""

from __future__ import annotations

import sys
from pathlib import Path

from dyadbot.training.step_cache import split_model_dir


def main() -> int:
    if len(sys.argv) != 2:
        print(__doc__.strip().splitlines()[2].strip(), file=sys.stderr)
        return 2
    done = split_model_dir(Path(sys.argv[1]))
    print(f"{sys.argv[1]}: " + (f"rewrote {', '.join(done)}" if done else "already per layer"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
