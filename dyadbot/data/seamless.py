"""Convert Seamless Interaction (per-participant files, plain or in webdataset tars) to clips.

Two phases, over the same worker processes (`run.Workers`):

1. *Participants.* Every tar shard and every participant of a plain folder is a task. Each
   participant is converted on its own (`seamless_read`) and parked as a half pair in
   `OUT/.dyadbot-data/seamless/pending/<V_S_I>/<id>.npz`: the partner may sit in another shard
   (shards are filled in set order), in another source, or come with a later run.
2. *Pairs.* Every interaction seen in phase 1 with exactly two parked participants becomes one
   two-person unit: lengths checked (more than 0.5 s apart: dropped) and trimmed to the
   shorter, speaking flags from both people's voice runs, then `assemble.cut_clips`. Its clips
   and ledger entry are written and the half pairs removed. One participant alone stays parked
   (a later run may bring the partner); more than two are skipped, never guessed.

A participant whose interaction is already in the ledger, or who is already parked, is passed
over without decoding, so a rerun writes nothing new; a shard read to its end is recorded
(`shards/<name>.json`: its size, time and what it held) and not opened again while it is
unchanged and all it gave is still parked or converted.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, replace
from pathlib import Path

from dyadbot.corpus.dataset import MAX_MISMATCH
from dyadbot.data import person, speaking
from dyadbot.data import summary as S
from dyadbot.data.assemble import ClipMeta, cut_clips
from dyadbot.data.errors import CorruptInput, SkipItem
from dyadbot.data.pairs import FileId, parse_file_id
from dyadbot.data.person import PersonTrack
from dyadbot.data.run import Workers, finish, report, report_drop, write_unit
from dyadbot.data.seamless_read import read_participant
from dyadbot.data.shards import FileSet, FolderPerson, Shard, Skipped, discover, stream_shard
from dyadbot.data.spec import FPS, ConvertSpec
from dyadbot.data.writer import (
    check_rules,
    ledger_name,
    prepare_output,
    read_ledger,
    state_dir,
    write_json,
    write_ledger,
)

DATASET = "seamless"
LABELS = ("improvised", "naturalistic")
SPLITS = ("train", "dev", "test")

DECISIONS = {
    "pairs": "two participants of one V_S_I interaction (participant ids may end in letters); "
             "one alone stays pending for a later run, more than two are skipped",
    "joints": "SMPL-H global_orient -> joint 0, body_pose[k] -> k+1, left_hand_pose[k] -> 25+k, "
              "right_hand_pose[k] -> 40+k (dyadbot.smplx_layout.SMPLH_TO_SMPLX)",
    "missing_joints": "jaw, left_eye, right_eye: absent in SMPL-H, written at rest (zero)",
    "lower_body": "hips, knees, ankles, feet at rest (not captured; Meta's renderer zeroes them)",
    "root": "camera frame turned upright (180 deg about x), then the person's mean heading turned "
            "to +z (facing the partner, who sits about where the camera is: inferred)",
    "neck_head": "each person's mean neck and head rotation removed (Meta's neck-artifact fix) "
                 "unless --keep-head-offset",
    "trans": "zero (smplh:translation is a per-camera estimate, not a shared world)",
    "betas": "zero (10)",
    "expressions": "left out: movement:expression is the Imitator model's own code, not FLAME; "
                   "expressions are zero (10) and clip.json marks the face stream absent",
    "hands": "absolute axis-angles (Seamless is fitted with flat_hand_mean=True), dyadbot's convention",
    "invalid_frames": "smplh:is_valid false or NaN; gaps up to --max-gap bridged by per-joint slerp, "
                      "longer gaps and gaps at the ends cut; a frame is kept only when both people are valid",
    "speaking": "metadata:vad runs merged over pauses < 0.3 s; a run < 1 s covered by the partner's "
                "voice or made only of fillers is a backchannel, not speaking",
    "audio": "48 kHz mono per participant resampled to 16 kHz (dyadbot.audio.resample); "
             "channel p of audio.wav is person p",
    "words": "metadata:transcript words with valid start/end; words without times are left out",
}


@dataclass(frozen=True)
class Seen:
    """What phase 1 learnt about one participant (or one item without a participant)."""

    file_id: FileId | None
    status: str  # "parked" (converted now or earlier), "done" (its interaction is in the ledger), "skipped"
    drop: S.Drop | None = None

    def to_json(self) -> dict:
        return {"id": self.file_id.text if self.file_id else None, "status": self.status,
                "drop": self.drop.to_json() if self.drop else None}

    @classmethod
    def from_json(cls, data: dict) -> Seen:
        d = data["drop"]
        fid = parse_file_id(data["id"]) if data["id"] else None
        return cls(fid, data["status"], S.Drop(d["reason"], d["seconds"], d["message"]) if d else None)


def _pending(out: Path, fid: FileId) -> Path:
    return state_dir(out, DATASET, "pending", fid.interaction, f"{fid.text}.npz")


def _tags(where: str) -> dict:
    """The release's label and split, when the path shows them (<label>/<split>/<batch>/...)."""
    parts = Path(where).parts
    tags = {"label": next((p for p in parts if p in LABELS), None),
            "split": next((p for p in parts if p in SPLITS), None)}
    return {k: v for k, v in tags.items() if v}


def _read(fs: FileSet, spec: ConvertSpec) -> PersonTrack:
    """The participant converted; numbers no rule foresaw are a CorruptInput, not a traceback."""
    try:
        track = read_participant(fs.file_id.text, fs.parts, fs.where, spec.centre_head, spec.max_gap_frames)
    except (ValueError, IndexError, TypeError, ArithmeticError) as e:
        raise CorruptInput(f"{fs.where}: participant {fs.file_id.text} cannot be converted "
                           f"({type(e).__name__}: {e})") from None
    return replace(track, tags=_tags(fs.where))


def _park(fs: FileSet, spec: ConvertSpec) -> Seen:
    """Convert one participant and keep it as a half pair on disk."""
    try:
        track = _read(fs, spec)
    except SkipItem as e:
        return Seen(fs.file_id, "skipped", S.Drop(e.reason, 0.0, str(e)))
    person.save(track, _pending(spec.out, fs.file_id))
    return Seen(fs.file_id, "parked")


def _status(out: Path, fid: FileId) -> str | None:
    """"done" or "parked" when an earlier run already converted this participant, else None."""
    if read_ledger(out, DATASET, fid.interaction) is not None:
        return "done"
    return "parked" if _pending(out, fid).is_file() else None


def _shard_record(out: Path, path: Path) -> Path:
    return state_dir(out, DATASET, "shards", ledger_name(str(path.resolve())))


def _stamp(path: Path) -> dict:
    st = path.stat()
    return {"path": str(path.resolve()), "size": st.st_size, "mtime_ns": st.st_mtime_ns}


def _replay(out: Path, path: Path) -> list[Seen] | None:
    """What an unchanged, fully read shard gave last time, if all of it is still parked or done."""
    record = _shard_record(out, path)
    try:
        data = json.loads(record.read_text(encoding="utf-8"))
        if data["shard"] != _stamp(path):
            return None
        seen = [Seen.from_json(s) for s in data["seen"]]
    except (OSError, ValueError, KeyError, TypeError):
        return None
    fresh = []
    for s in seen:
        if s.status != "skipped":
            status = _status(out, s.file_id)
            if status is None:
                return None  # its half pair is gone: read the shard again
            s = Seen(s.file_id, status)
        fresh.append(s)
    return fresh


def _phase1(task: tuple[Shard | FolderPerson, ConvertSpec]) -> list[Seen]:
    """Convert and park the participants of one shard or folder participant."""
    item, spec = task
    seen: list[Seen] = []
    known: set[FileId] = set()

    def wanted(fid: FileId) -> bool:
        status = _status(spec.out, fid)
        if status is None:
            return True
        if fid not in known:
            known.add(fid)
            seen.append(Seen(fid, status))
        return False

    if isinstance(item, FolderPerson):
        if wanted(item.file_id):
            try:
                seen.append(_park(item.read(), spec))
            except SkipItem as e:
                seen.append(Seen(item.file_id, "skipped", S.Drop(e.reason, 0.0, str(e))))
        return seen
    replayed = _replay(spec.out, item.path)
    if replayed is not None:
        return replayed
    stamp = _stamp(item.path)
    for got in stream_shard(item.path, wanted):
        if isinstance(got, Skipped):
            seen.append(Seen(got.file_id, "skipped", S.Drop(got.error.reason, 0.0, str(got.error))))
        else:
            seen.append(_park(got, spec))
    write_json(_shard_record(spec.out, item.path), {"shard": stamp, "seen": [s.to_json() for s in seen]})
    return seen


def _pair(task: tuple[str, tuple[FileId, FileId], ConvertSpec]) -> S.UnitResult:
    """Clips of one interaction from its two parked participants."""
    key, fids, spec = task
    paths = [_pending(spec.out, f) for f in fids]
    try:
        a, b = (person.load(p) for p in paths)
    except SkipItem as e:
        return S.UnitResult(key, drops=[S.Drop(e.reason, 0.0, f"{key}: {e}")])
    seconds = max(a.n_frames, b.n_frames) / FPS
    if abs(a.n_frames - b.n_frames) > MAX_MISMATCH * FPS:
        msg = (f"{key}: {a.name} has {a.seconds:.2f} s and {b.name} {b.seconds:.2f} s of motion; "
               f"more than {MAX_MISMATCH:g} s apart, so the pair is skipped")
        result = S.UnitResult(key, seconds, drops=[S.Drop(S.LENGTHS_DIFFER, seconds, msg)])
        write_ledger(spec.out, DATASET, result)
    else:
        T = min(a.n_frames, b.n_frames)
        drops = [S.Drop(S.TAIL, seconds - T / FPS)] if seconds > T / FPS else []
        people = [a.trimmed(T), b.trimmed(T)]
        runs = [speaking.floor_runs(p.voice, q.voice, p.words, speaking.VAD_MERGE_GAP_S)
                for p, q in (people, people[::-1])]
        flags = [speaking.flags(r, T) for r in runs]
        meta = ClipMeta(DATASET, f"seamless-{key}", ("dyad",), {"body": True, "hands": True, "face": False},
                        "absolute", ("jaw and eyes at rest: SMPL-H has none", "legs at rest",
                                     "expressions left out: Imitator code, not FLAME"),
                        tuple(sorted(a.tags.items())))
        clips, cut = cut_clips(people, flags, spec, meta, f"seamless:{key}")
        figures = {k: a.figures.get(k, 0) + b.figures.get(k, 0) for k in sorted({*a.figures, *b.figures})}
        result = write_unit(spec, DATASET, key, seconds, clips, drops + cut, figures)
    for p in paths:
        p.unlink(missing_ok=True)
    return result


def _interactions(seen: list[Seen], spec: ConvertSpec, summary: S.Summary) -> list[tuple]:
    """Phase 2 tasks (pairs); every other interaction's outcome goes straight into `summary`."""
    by_key: dict[str, dict[FileId, str]] = {}
    for s in seen:
        if s.file_id is not None:
            by_key.setdefault(s.file_id.interaction, {})[s.file_id] = s.status
    tasks = []
    for key in sorted(by_key):
        done = read_ledger(spec.out, DATASET, key)
        if done is not None:
            report(done)  # a rerun prints the same lines as the run that did the work
            summary.add(done)
            continue
        folder = state_dir(spec.out, DATASET, "pending", key)
        parked = sorted(p.stem for p in folder.glob("*.npz")) if folder.is_dir() else []
        skipped = sorted(f.text for f, st in by_key[key].items() if st == "skipped" and f.text not in parked)
        if not parked:
            continue  # every participant was skipped (each with its own line)
        frames = max(person.saved_frames(folder / f"{n}.npz") for n in parked)
        seconds = frames / FPS
        who = ", ".join(parked + skipped)
        if len(parked) + len(skipped) > 2:
            drop = S.Drop(S.CROWDED, seconds, f"{key}: {len(parked) + len(skipped)} participants ({who}); "
                                              "a pair has two, so the interaction is skipped")
        elif skipped:
            drop = S.Drop(S.PARTNER_UNUSABLE, seconds, f"{key}: {parked[0]} has no usable partner "
                                                      f"({skipped[0]} was skipped above)")
        elif len(parked) == 1:
            drop = S.Drop(S.PARTNER_MISSING, seconds, f"{key}: only {parked[0]} found; its partner is in "
                                                     "none of the sources (kept pending for a later run)")
        else:
            tasks.append((key, tuple(parse_file_id(n) for n in parked), spec))
            continue
        result = S.UnitResult(key, seconds, drops=[drop])
        report(result)
        summary.add(result)
    return tasks


def convert_seamless(spec: ConvertSpec) -> tuple[S.Summary, Path | None]:
    """Convert every Seamless participant under `spec.sources`; (summary, info JSON path or None)."""
    prepare_output(spec.out)
    check_rules(spec.out, DATASET, spec.rules())
    summary = S.Summary(DATASET, "interaction")
    tasks, foreign = discover(spec.sources, spec.out)
    for e in foreign:
        summary.add_drop(report_drop(S.Drop(e.reason, 0.0, str(e))))
    # shards an earlier run read to the end are answered here, without starting a worker
    known = [_replay(spec.out, t.path) if isinstance(t, Shard) else None for t in tasks]
    seen: list[Seen] = []
    with Workers(spec.jobs, spec.progress) as workers:
        fresh = workers.map(_phase1, [(t, spec) for t, k in zip(tasks, known, strict=True) if k is None],
                            "participants")
        for batch in (k if k is not None else next(fresh) for k in known):
            for s in batch:
                if s.drop is not None:
                    summary.add_drop(report_drop(s.drop))
                seen.append(s)
        fresh.close()
        for result in workers.map(_pair, _interactions(seen, spec, summary), "pairs"):
            report(result)
            summary.add(result)
    summary.units.sort(key=lambda u: u.key)
    return summary, finish(spec, summary, DECISIONS)
