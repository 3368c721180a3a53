"""Sub-commands for the synthetic conversation corpus: `dyadbot corpus synth|info`."""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path

from dyadbot.cli.common import command
from dyadbot.errors import InputError


def _number(value: str, flag: str) -> float:
    try:
        x = float(value)
    except ValueError:
        raise InputError(f"{flag} must be a number, got {value!r}") from None
    if not math.isfinite(x):
        raise InputError(f"{flag} must be a finite number, got {value!r}")
    return x


def _integer(value: str, flag: str) -> int:
    try:
        return int(value)
    except ValueError:
        raise InputError(f"{flag} must be a whole number, got {value!r}") from None


def cmd_synth(args) -> int:
    from dyadbot.corpus.writer import CorpusSpec, synth_corpus

    spec = CorpusSpec(Path(args.output), _number(args.hours, "--hours"), _integer(args.seed, "--seed"),
                      _number(args.clip_seconds, "--clip-seconds"), _integer(args.jobs, "--jobs"),
                      _integer(args.identities, "--identities"))
    t0 = time.perf_counter()
    info = synth_corpus(spec, progress=not args.quiet)
    wall = time.perf_counter() - t0
    c = info["counts"]
    print(f"wrote {info['n_clips']} clip(s), {info['seconds'] / 3600:.3f} h, to {spec.out} in {wall:.1f} s "
          f"({info['seconds'] / wall:.1f} s of corpus per s); {c['turn_start']} turns, "
          f"{c['gesture_stroke']} strokes, {c['nod']} nods, {c['backchannel']} backchannels, "
          f"{c['smile']} smiles", file=sys.stderr)
    return 0


def cmd_info(args) -> int:
    from dyadbot.corpus.dataset import iter_clips

    n = 0
    seconds = 0.0
    for clip in iter_clips(args.folder):
        n += 1
        seconds += clip.duration
    print(f"{args.folder}: {n} usable clip(s), {seconds / 3600:.3f} h")
    return 0


def register(sub) -> None:
    corpus = sub.add_parser("corpus", help="synthetic two-person conversation corpus",
                            description="Synthetic two-person conversation corpus (see docs/corpus.md).")
    csub = corpus.add_subparsers(dest="corpus_command", metavar="ACTION")

    def _help(args) -> int:
        corpus.print_help()
        return 2

    corpus.set_defaults(func=_help)
    p = command(csub, "synth", "synthesise a seeded conversation corpus (espeak-ng speech, SMPL-X motion)",
                "dyadbot corpus synth --hours 1 --seed 0 -o corpus --jobs 2", cmd_synth)
    p.add_argument("--hours", required=True, help="amount of conversation to make (hours, > 0)")
    p.add_argument("--seed", default="0", help="random seed; the same seed gives identical files (default 0)")
    p.add_argument("-o", "--output", required=True, help="folder to write the corpus into")
    p.add_argument("--clip-seconds", default="30", help="length of each clip in seconds (default 30)")
    p.add_argument("--jobs", default="1", help="worker processes (default 1; results are identical)")
    p.add_argument("--identities", default="8", help="number of synthetic people (default 8)")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    p = command(csub, "info", "count the usable clips of a corpus folder (ours or HoCo-like)",
                "dyadbot corpus info corpus", cmd_info)
    p.add_argument("folder", help="corpus folder")
