"""Convert BEAT2 (one captured speaker: SMPL-X npz, 16 kHz wav, TextGrid) to speaker-only clips.

Layouts read: the release's `beat_english_v2.0.0/` (`smplxflame_30/<id>.npz`,
`wave16k/<id>.wav`, `textgrid/<id>.TextGrid`), a folder holding such a release folder, or a
flat folder of `<id>.npz` + `<id>.wav` (+ `<id>.TextGrid`), as `dyadbot.corpus.iter_beat2`
reads. One file is one unit.

- Motion: `dyadbot.importers.beat2.read` (SMPL-X, already dyadbot's layout and y-up world);
  FLAME expressions (100) are kept, so the face stream is present.
- Hands: BEAT2 stores hand poses as offsets from the SMPL-X mean hand (flat_hand_mean=False).
  With `--smplx-model` the mean is added (`importers.hands.HandBasis`) and hands are absolute;
  without it they are written as stored and clip.json says so.
- Speaker-only: P = 1, mono audio, clip.json `"roles": ["speaker"]`, `"speaker_only": true`,
  and the motion's source ends in "speaker-only". There is no listener and no partner audio,
  so such a person must never stand in as a listener.
- Speaking: from the TextGrid words merged over pauses < 0.5 s. The conversation files (type
  1) hold listening stretches, when the off-capture partner talks; "speaking throughout" would
  make them speaker windows. Without a TextGrid only a monologue (type 0) is kept, speaking
  throughout.
"""

from __future__ import annotations

import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from dyadbot import smplx_layout as L
from dyadbot.audio import AudioError, TranscriptError, load_audio, read_words
from dyadbot.corpus.dataset import BEAT2_MAX_MISMATCH
from dyadbot.data import speaking
from dyadbot.data import summary as S
from dyadbot.data.assemble import ClipMeta, cut_clips
from dyadbot.data.errors import (
    CorruptInput,
    ForeignInput,
    IncompleteInput,
    MismatchedInput,
    SkipItem,
)
from dyadbot.data.person import PersonTrack, fit_length, samples_for, to_pcm16
from dyadbot.data.run import Workers, finish, report, write_unit
from dyadbot.data.spec import FPS, SR, ConvertSpec
from dyadbot.data.writer import check_rules, prepare_output, read_ledger
from dyadbot.errors import MotionFormatError
from dyadbot.importers import beat2
from dyadbot.importers.hands import HandBasis

DATASET = "beat2"
MONOLOGUE = "0"  # the type field of <speaker>_<name>_<type>_<start>_<end>

DECISIONS = {
    "roles": "speaker-only: one person (P = 1), mono audio, clip.json roles [\"speaker\"] and "
             "speaker_only true, motion source ends in 'speaker-only'; never a listener",
    "motion": "SMPL-X poses, trans and betas as stored (dyadbot.importers.beat2); FLAME expressions kept",
    "speaking": "TextGrid words merged over pauses < 0.5 s; without a TextGrid only monologues "
                "(type 0) are kept, speaking throughout",
    "audio": "wave16k mono, cut to the motion (BEAT2 wavs run on, up to 1 s allowed)",
}


@dataclass(frozen=True)
class Beat2File:
    """The files of one BEAT2 recording."""

    stem: str
    npz: Path
    wav: Path
    textgrid: Path | None


def _release(folder: Path) -> list[Beat2File]:
    motion, wave, grid = folder / "smplxflame_30", folder / "wave16k", folder / "textgrid"
    return [Beat2File(p.stem, p, wave / f"{p.stem}.wav",
                      (grid / f"{p.stem}.TextGrid") if (grid / f"{p.stem}.TextGrid").is_file() else None)
            for p in sorted(motion.glob("*.npz"))]


def discover(sources: tuple[Path, ...]) -> list[Beat2File]:
    """Every recording under the sources, in a fixed order."""
    found: list[Beat2File] = []
    for src in sources:
        if src.is_file():
            folders, flat = [], [src]
        elif (src / "smplxflame_30").is_dir():
            folders, flat = [src], []
        else:
            folders = sorted(p for p in src.iterdir() if (p / "smplxflame_30").is_dir())
            flat = [] if folders else sorted(src.glob("*.npz"))
        for folder in folders:
            found += _release(folder)
        for p in flat:
            grid = p.with_suffix(".TextGrid")
            found.append(Beat2File(p.stem, p, p.with_suffix(".wav"), grid if grid.is_file() else None))
    return found


def _hands(poses: np.ndarray, basis: HandBasis | None) -> np.ndarray:
    if basis is None:
        return poses
    out = poses.copy()
    for side, joints in (("left", L.LEFT_HAND), ("right", L.RIGHT_HAND)):
        cols = L.pose_columns(joints)
        out[:, cols] = basis.absolute(side, poses[:, cols])
    return out


def read_track(f: Beat2File, basis: HandBasis | None) -> tuple[PersonTrack, np.ndarray]:
    """(the speaker's track, speaking flags) of one BEAT2 recording."""
    try:
        with zipfile.ZipFile(f.npz) as zf:
            names = {n.removesuffix(".npy") for n in zf.namelist()}
    except (OSError, zipfile.BadZipFile) as e:
        raise CorruptInput(f"{f.npz}: not a readable .npz ({type(e).__name__})") from None
    if not {"poses", "expressions"} <= names:
        raise ForeignInput(f"{f.npz}: not a BEAT2 motion file (arrays: {', '.join(sorted(names)[:6])}); "
                           "is it a file of another dataset?")
    if not f.wav.is_file():
        raise IncompleteInput(f"{f.npz}: no {f.wav.name} beside it (BEAT2 needs the wav)")
    try:
        m = beat2.read(f.npz)
        audio, _ = load_audio(f.wav, sr=SR)
        words = tuple(read_words(f.textgrid)) if f.textgrid else ()
    except (MotionFormatError, AudioError, TranscriptError) as e:
        raise CorruptInput(str(e)) from None
    if abs(m.fps - FPS) > 1e-6:
        raise MismatchedInput(f"{f.npz}: motion at {m.fps:g} fps; the trainer reads {FPS:g} fps")
    T = m.n_frames
    gap = abs(audio.shape[0] / SR - m.duration)
    if gap > BEAT2_MAX_MISMATCH:
        raise MismatchedInput(f"{f.npz}: audio {audio.shape[0] / SR:.2f} s and motion {m.duration:.2f} s "
                              f"differ by more than {BEAT2_MAX_MISMATCH:g} s")
    if f.textgrid is not None:
        flags = speaking.flags(speaking.merge(speaking.word_spans(words), speaking.WORD_MERGE_GAP_S), T)
    elif f.stem.split("_")[2:3] == [MONOLOGUE]:
        flags = np.ones(T, bool)
    else:
        raise IncompleteInput(f"{f.npz}: no TextGrid; a conversation recording needs word timings to "
                              "tell speaking from listening")
    track = PersonTrack(f.stem, _hands(m.poses[0], basis), m.expressions[0], m.betas[0], np.ones(T, bool),
                        to_pcm16(fit_length(audio, samples_for(T))), words, figures={"words": len(words)})
    return track, flags


def _convert(task: tuple[Beat2File, ConvertSpec]) -> S.UnitResult:
    f, spec = task
    done = read_ledger(spec.out, DATASET, f.stem)
    if done is not None:
        return done
    try:
        basis = HandBasis.from_smplx_model(spec.smplx_model) if spec.smplx_model else None
        track, flags = read_track(f, basis)
    except SkipItem as e:
        return S.UnitResult(f.stem, drops=[S.Drop(e.reason, 0.0, str(e))])
    hands = "absolute" if basis else "offsets from the SMPL-X mean hand (BEAT2 as stored)"
    meta = ClipMeta(DATASET, f"beat2-{f.stem}", ("speaker",), {"body": True, "hands": True, "face": True},
                    hands, ("speaker-only: no listener, no partner audio",))
    clips, drops = cut_clips([track], [flags], spec, meta, f"beat2:{f.stem} speaker-only")
    return write_unit(spec, DATASET, f.stem, track.seconds, clips, drops, track.figures)


def convert_beat2(spec: ConvertSpec) -> tuple[S.Summary, Path | None]:
    """Convert every BEAT2 recording under `spec.sources`; (summary, info JSON path or None)."""
    prepare_output(spec.out)
    check_rules(spec.out, DATASET, spec.rules())
    if spec.smplx_model is not None:
        HandBasis.from_smplx_model(spec.smplx_model)  # a bad model file stops the run at once
    summary = S.Summary(DATASET, "file")
    with Workers(spec.jobs, spec.progress) as workers:
        for result in workers.map(_convert, [(f, spec) for f in discover(spec.sources)], "beat2"):
            report(result)
            summary.add(result)
    hands = ("absolute (SMPL-X mean hand added from --smplx-model)" if spec.smplx_model else
             "offsets from the SMPL-X mean hand, as BEAT2 stores them (flat_hand_mean=False); "
             "give --smplx-model to make them absolute like Seamless")
    return summary, finish(spec, summary, {**DECISIONS, "hands": hands})
