"""Sub-commands that turn public datasets into the training layout: `dyadbot data seamless|beat2|hoco`."""

from __future__ import annotations

import time
import warnings
from pathlib import Path

from dyadbot.cli.common import command, number, output_dir, whole_number


def _spec(args):
    from dyadbot.data.spec import ConvertSpec, check_spec

    output_dir(args.output, "-o")
    spec = ConvertSpec(tuple(Path(s) for s in args.sources), Path(args.output), whole_number(args.jobs, "--jobs"),
                       number(args.min_seconds, "--min-seconds"), number(args.max_gap, "--max-gap"),
                       number(args.max_clip_seconds, "--max-clip-seconds"),
                       centre_head=not getattr(args, "keep_head_offset", False),
                       smplx_model=Path(args.smplx_model) if getattr(args, "smplx_model", None) else None,
                       progress=not args.quiet)
    check_spec(spec)
    return spec


def _run(args, convert) -> int:
    from dyadbot.data.run import SkippedItem, nothing_usable

    spec = _spec(args)
    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("always", SkippedItem)  # one line per skipped item, even if alike
        summary, info = convert(spec)
    wall = time.perf_counter() - t0
    print("\n".join(summary.lines()))
    if info is None:
        raise nothing_usable(spec, summary)
    converted = sum(u.kept for u in summary.units if not u.done_before)
    speed = f" ({converted / wall:.0f} s of clips converted per s)" if converted and wall > 0 else ""
    print(f"wrote {info} in {wall:.1f} s{speed}")
    return 0


def cmd_seamless(args) -> int:
    from dyadbot.data.seamless import convert_seamless

    return _run(args, convert_seamless)


def cmd_beat2(args) -> int:
    from dyadbot.data.beat2 import convert_beat2

    return _run(args, convert_beat2)


def cmd_hoco(args) -> int:
    from dyadbot.data.hoco import convert_hoco

    return _run(args, convert_hoco)


def _common(p) -> None:
    p.add_argument("sources", nargs="+", metavar="SRC", help="source folders or files")
    p.add_argument("-o", "--output", required=True, help="folder to write the clips into (resumable)")
    p.add_argument("--jobs", default="1", help="worker processes (default 1; the files are the same for any N)")
    p.add_argument("--min-seconds", default="10", help="drop valid pieces shorter than this (default 10)")
    p.add_argument("--max-gap", default="0.5",
                   help="bridge invalid gaps up to this many seconds by slerp, cut longer ones (default 0.5)")
    p.add_argument("--max-clip-seconds", default="60", help="split longer pieces into clips (default 60)")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar")


def register(sub) -> None:
    data = sub.add_parser("data", help="turn public datasets into the training layout",
                          description="Turn public datasets into the training layout (see docs/data.md).")
    dsub = data.add_subparsers(dest="data_command", metavar="DATASET")

    def _help(args) -> int:
        data.print_help()
        return 2

    data.set_defaults(func=_help)
    p = command(dsub, "seamless", "Seamless Interaction pairs (folders or webdataset tar shards) → two-person clips",
                "dyadbot data seamless improvised/train/0000 -o clips --jobs 2", cmd_seamless)
    _common(p)
    p.add_argument("--keep-head-offset", action="store_true",
                   help="keep each person's mean neck and head rotation (by default it is removed)")
    p = command(dsub, "beat2", "BEAT2 recordings (SMPL-X npz + wav + TextGrid) → speaker-only clips",
                "dyadbot data beat2 BEAT2/beat_english_v2.0.0 -o clips", cmd_beat2)
    _common(p)
    p.add_argument("--smplx-model", metavar="NPZ", default=None,
                   help="SMPL-X model file (e.g. SMPLX_NEUTRAL_2020.npz): add its mean hand so hands are absolute")
    p = command(dsub, "hoco", "HoCo-style two-person folders → two-person clips",
                "dyadbot data hoco my_dyads -o clips", cmd_hoco)
    _common(p)
