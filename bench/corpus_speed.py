"""Synthesis speed of `dyadbot corpus synth`: seconds of corpus per second of wall time.

    .venv/bin/python bench/corpus_speed.py [--hours 0.05] [--jobs 1,2]

Each run writes a fresh corpus (same seed) to a temporary folder; the files of every run are
compared, so the figure for --jobs N is for output identical to --jobs 1.
"""

from __future__ import annotations

import argparse
import hashlib
import tempfile
import time
from pathlib import Path

from dyadbot.corpus import CorpusSpec, synth_corpus


def _digest(root: Path) -> str:
    h = hashlib.sha256()
    for p in sorted(root.rglob("*")):
        if p.is_file():
            h.update(str(p.relative_to(root)).encode())
            h.update(p.read_bytes())
    return h.hexdigest()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--hours", type=float, default=0.05)
    ap.add_argument("--jobs", default="1,2")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    digests = set()
    for jobs in (int(j) for j in args.jobs.split(",")):
        with tempfile.TemporaryDirectory() as tmp:
            out = Path(tmp) / "corpus"
            t0 = time.perf_counter()
            info = synth_corpus(CorpusSpec(out, args.hours, args.seed, jobs=jobs), progress=False)
            wall = time.perf_counter() - t0
            digests.add(_digest(out))
        print(f"jobs={jobs}: {info['seconds']:.0f} s of corpus ({info['n_clips']} clips) in {wall:.1f} s "
              f"= {info['seconds'] / wall:.1f} s of corpus per s")
    print("outputs identical across job counts:", len(digests) == 1)


if __name__ == "__main__":
    main()
