"""Sub-commands for the synthetic conversation corpus: `dyadbot corpus synth|info|stats`."""

from __future__ import annotations

import json
import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from dyadbot.cli.common import command, number, whole_number
from dyadbot.errors import InputError


def cmd_synth(args) -> int:
    from dyadbot.cli.common import output_dir
    from dyadbot.corpus.writer import CorpusSpec, synth_corpus

    output_dir(args.output, "corpus folder")
    spec = CorpusSpec(Path(args.output), number(args.hours, "--hours"), whole_number(args.seed, "--seed"),
                      number(args.clip_seconds, "--clip-seconds"), whole_number(args.jobs, "--jobs"),
                      whole_number(args.identities, "--identities"))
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


# --- stats: per-part liveliness (dyadbot.liveliness) -------------------------------------------

@dataclass(frozen=True)
class _Measured:
    """The pooled liveliness rows ("speaker", maybe "listener") of one input (or the reference)."""

    label: str
    clips: int
    people: int
    rows: dict  # role -> dyadbot.liveliness.Liveliness


def _motion_files(path: Path) -> list[Path]:
    """The motion files of a file, a corpus folder (sub-folders with motion.npz) or a folder of files."""
    from dyadbot.importers import ACCEPTED, MOTION_SUFFIXES

    if path.is_file():
        return [path]
    if not path.is_dir():
        raise InputError(f"{path}: no such file or folder")
    found = [path / "motion.npz"] if (path / "motion.npz").is_file() else []
    for child in sorted(path.iterdir()):
        if child.is_dir() and (child / "motion.npz").is_file():
            found.append(child / "motion.npz")
        elif child.is_file() and child.suffix.lower() in MOTION_SUFFIXES and child.name != "motion.npz":
            found.append(child)
    if not found:
        raise InputError(f"{path}: no motion found; give a corpus folder (one sub-folder per clip with "
                         f"motion.npz), a folder of motion files or motion files ({ACCEPTED})")
    return found


def _load_any(path: Path):
    from dyadbot.importers import load_motion
    from dyadbot.motion import DyadMotion

    return DyadMotion.load(path) if path.name == "motion.npz" else load_motion(path)


def _measure(paths: list[str], label: str) -> _Measured:
    """Pool every person of every clip under `paths`: speaking frames make the "speaker" row,
    the others the "listener" row. Without a speaking annotation (every flag the same, as the
    BEAT2, AMASS and SHOW importers give) all frames make the "speaker" row."""
    from dyadbot.liveliness import LivelinessPool

    speaking, listening = LivelinessPool(), LivelinessPool()
    clips = people = 0
    any_speaking = any_listening = False
    for path in (f for p in paths for f in _motion_files(Path(p))):
        motion = _load_any(path)
        clips += 1
        for i in range(motion.n_people):
            flags = motion.speaking[i]
            any_speaking |= bool(flags.any())
            any_listening |= not bool(flags.all())
            speaking.add_split(listening, motion.poses[i], motion.fps, flags, where=f"{path} person {i + 1}")
            people += 1
    if not any_speaking:  # no annotation: every frame went to `listening`
        rows = {"speaker": listening.result(label)}
    else:
        rows = {"speaker": speaking.result(f"{label} (speaking frames)")}
        if any_listening and listening.usable:
            rows["listener"] = listening.result(f"{label} (listening frames)")
    return _Measured(label, clips, people, rows)


def _fmt(x: float, digits: int = 3) -> str:
    return f"{x:.{digits}f}" if math.isfinite(x) else "-"


def _row_table(m: _Measured, role: str, reference=None) -> list[str]:
    """The plain-text block of one row: parts, then strokes, nods and head bands."""
    from dyadbot.liveliness import ratio

    live = m.rows[role]
    ratios = ratio(live, reference) if reference is not None else None
    lines = [f"{m.label} [{role}]: {live.frames} frames, {live.seconds:.1f} s, "
             f"{m.clips} clip(s), {m.people} person-clip(s)"]
    head = f"  {'part':<18} {'std':>7} {'speed':>7} {'speed/std':>9}"
    lines.append(head + (f" {'std ratio':>9} {'jitter ratio':>12}" if ratios else ""))
    for name, s in live.parts.items():
        line = f"  {name:<18} {_fmt(s.std, 4):>7} {_fmt(s.speed):>7} {_fmt(s.speed_over_std, 2):>9}"
        if ratios:
            r = ratios[name]
            line += f" {_fmt(r.std_ratio, 2):>9} {_fmt(r.jitter_ratio, 2):>12}"
        lines.append(line)
    bands = "  ".join(f"{k} {_fmt(v, 2)}" for k, v in live.head_bands.items())
    lines.append(f"  stroke rate {_fmt(live.stroke_rate, 2)}/s   head peak rate {_fmt(live.head_peak_rate, 2)}/s")
    lines.append(f"  head pitch+yaw power: {bands}")
    return lines


def _stats_json(inputs: list[_Measured], reference: _Measured | None) -> dict:
    from dyadbot.liveliness import ratio

    def block(m: _Measured, ref) -> dict:
        rows = {}
        for role, live in m.rows.items():
            rows[role] = live.to_json()
            if ref is not None:
                rows[role]["ratio"] = {k: v.to_json() for k, v in ratio(live, ref).items()}
        return {"label": m.label, "clips": m.clips, "person_clips": m.people, "rows": rows}

    ref = reference.rows["speaker"] if reference else None
    return {"units": {"std": "rad", "speed": "rad/s", "speed_over_std": "1/s", "stroke_rate": "1/s",
                      "head_peak_rate": "1/s", "head_bands": "share of head pitch+yaw power"},
            "reference": block(reference, None) if reference else None,
            "inputs": [block(m, ref) for m in inputs]}


def cmd_stats(args) -> int:
    from dyadbot.atomic import atomic_output
    from dyadbot.cli.common import output_path

    out = output_path(args.json, (".json",), "--json")
    reference = _measure(args.against, "reference " + ", ".join(args.against)) if args.against else None
    inputs = [_measure([p], p) for p in args.inputs]
    lines = []
    if reference:
        for role in reference.rows:
            lines += _row_table(reference, role) + [""]
    ref_speaker = reference.rows["speaker"] if reference else None
    for m in inputs:
        for role in m.rows:
            lines += _row_table(m, role, ref_speaker) + [""]
    print("\n".join(lines).rstrip())
    if out:
        with atomic_output(out) as tmp:
            tmp.write_text(json.dumps(_stats_json(inputs, reference), indent=2) + "\n")
        print(f"wrote {out}", file=sys.stderr)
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
    p = command(csub, "stats", "per-part liveliness (pose std, angular speed, speed/std, strokes, nods) "
                "of corpora or motion files, optionally against real data (see docs/corpus.md)",
                "dyadbot corpus stats corpus --against ../shared/data/beat2_scott/2_scott_0_1_1.npz", cmd_stats)
    p.add_argument("inputs", nargs="+", metavar="DIR_OR_FILE",
                   help="corpus folder, folder of motion files, or motion file (one row set each)")
    p.add_argument("--against", nargs="+", metavar="REAL", default=None,
                   help="reference motion (pooled); adds std and jitter ratios against its speaker row")
    p.add_argument("--json", metavar="OUT", default=None, help="also write the figures to this .json file")
