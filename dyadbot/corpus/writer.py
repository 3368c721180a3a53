"""Write a synthetic corpus: per-clip files and corpus.json, atomically and reproducibly.

Same seed → byte-identical files: every clip has its own seeded stream, espeak-ng gets fixed
arguments, the .npz archives carry a fixed timestamp, and corpus.json holds no wall time.
`jobs > 1` spreads clips over processes; each clip's files are the same as with one job.
"""

from __future__ import annotations

import json
import math
import multiprocessing
import subprocess
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

from dyadbot.atomic import atomic_output
from dyadbot.corpus.clip import FPS, Clip, RuleParams, build_clip
from dyadbot.corpus.events import KINDS, write_events
from dyadbot.corpus.identity import Identity, make_identities
from dyadbot.corpus.speech import PROSODY, SR, espeak_path
from dyadbot.errors import InputError

FORMAT = "dyadbot-corpus"
VERSION = 1
CLIP_FILES = ("motion.npz", "audio.wav", "words.json", "events.csv")


@dataclass(frozen=True)
class CorpusSpec:
    """What to synthesise."""

    out: Path
    hours: float
    seed: int
    clip_seconds: float = 30.0
    jobs: int = 1
    n_identities: int = 8

    @property
    def n_clips(self) -> int:
        return max(1, math.ceil(self.hours * 3600.0 / self.clip_seconds - 1e-9))


def check_spec(spec: CorpusSpec) -> None:
    """Raise InputError (one line) for unusable settings, before any work starts."""
    if not (isinstance(spec.hours, float | int) and math.isfinite(spec.hours) and spec.hours > 0):
        raise InputError(f"--hours {spec.hours!r}: give a positive number of hours, e.g. --hours 0.5")
    if spec.hours > 10_000:
        raise InputError(f"--hours {spec.hours:g} is more than 10000 hours; give a smaller corpus")
    if not (math.isfinite(spec.clip_seconds) and 5.0 <= spec.clip_seconds <= 600.0):
        raise InputError(f"--clip-seconds {spec.clip_seconds:g}: use 5 to 600 seconds")
    if not 1 <= spec.jobs <= 256:
        raise InputError(f"--jobs {spec.jobs}: use 1 to 256 processes")
    if not 0 <= spec.seed < 2**63:
        raise InputError(f"--seed {spec.seed}: use a whole number from 0 to 2**63 - 1")
    if not 2 <= spec.n_identities <= 64:
        raise InputError(f"{spec.n_identities} identities: use 2 to 64")


def prepare_output(out: Path) -> None:
    """Create the output folder (parents too) and make sure we can write in it."""
    if out.exists() and not out.is_dir():
        raise InputError(f"-o {out}: is a file, not a folder; give a folder for the corpus")
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / ".dyadbot-write-test"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as e:
        raise InputError(f"-o {out}: cannot write there ({e.strerror or e}); choose a writable folder") from None


def save_audio(clip: Clip, path: Path) -> None:
    import soundfile as sf

    with atomic_output(path) as tmp:
        sf.write(str(tmp), clip.audio.T, SR, subtype="PCM_16", format="WAV")


def _json(path: Path, data: object) -> None:
    with atomic_output(path) as tmp:
        tmp.write_text(json.dumps(data, indent=1, sort_keys=False) + "\n", encoding="utf-8")


def write_clip(clip: Clip, folder: Path) -> None:
    """The four files of one clip (each atomic; the motion last)."""
    folder.mkdir(parents=True, exist_ok=True)
    save_audio(clip, folder / "audio.wav")
    _json(folder / "words.json", {"names": list(clip.motion.names), "words": [list(w) for w in clip.words]})
    write_events(folder / "events.csv", clip.events)
    clip.motion.save(folder / "motion.npz")


def _clip_job(args: tuple[Path, int, int, float, list[Identity], RuleParams]) -> dict:
    out, seed, index, seconds, identities, params = args
    clip = build_clip(seed, index, seconds, identities, params)
    write_clip(clip, out / clip.name)
    counts = Counter(e.kind for e in clip.events)
    return {"name": clip.name, "people": list(clip.motion.names), "seconds": clip.motion.duration,
            "counts": {k: counts.get(k, 0) for k in KINDS}}


def espeak_version() -> str:
    res = subprocess.run([espeak_path(), "--version"], capture_output=True, text=True, check=False)
    return " ".join(res.stdout.split())


def synth_corpus(spec: CorpusSpec, params: RuleParams | None = None, progress: bool = True) -> dict:
    """Synthesise the corpus described by `spec`; returns the corpus.json content."""
    check_spec(spec)
    espeak_path()
    prepare_output(spec.out)
    params = params or RuleParams()
    identities = make_identities(spec.seed, spec.n_identities)
    tasks = [(spec.out, spec.seed, i, float(spec.clip_seconds), identities, params) for i in range(spec.n_clips)]
    from tqdm import tqdm

    bar = tqdm(total=len(tasks), unit="clip", desc="corpus synth", disable=not progress, leave=False)
    clips = []
    try:
        if spec.jobs == 1:
            for task in tasks:
                clips.append(_clip_job(task))
                bar.update()
        else:
            ctx = multiprocessing.get_context("spawn")
            with ctx.Pool(min(spec.jobs, len(tasks))) as pool:
                for summary in pool.imap(_clip_job, tasks, chunksize=1):
                    clips.append(summary)
                    bar.update()
    finally:
        bar.close()
    total = Counter()
    for c in clips:
        total.update(c["counts"])
    info = {
        "format": FORMAT, "version": VERSION, "seed": int(spec.seed), "hours": float(spec.hours),
        "clip_seconds": float(spec.clip_seconds), "n_clips": len(clips),
        "seconds": round(sum(c["seconds"] for c in clips), 3), "sample_rate": SR, "fps": FPS,
        "expression_dim": 100, "espeak_ng": espeak_version(),
        "identities": [i.to_dict() for i in identities],
        "rules": params.to_dict(), "prosody": {k: v.to_dict() for k, v in PROSODY.items()},
        "counts": {k: total.get(k, 0) for k in KINDS}, "clips": clips,
    }
    _json(spec.out / "corpus.json", info)
    return info
