"""`dyadbot evaluate`: held-out clips → every row's motion → metrics → `EvaluationResult`.

Rows: the ground truth (reference), the ground truth shifted 3 s, the mean pose and a random
training clip (with `train_data`), the ground truth through the first model's VQ-VAEs (the
tokenizer ceiling, `ceiling.py`), then each model, generated through the runtime
(`dyadbot.generator`: `load_model`, `load_conversation`, `generate`) with sampling seeds
`seed … seed + seeds − 1`, each clip's stereo audio.wav and (by default) its words.json.
Emotion editing generates the first `edit_clips` clips again with the style of the held-out
corpus's happy turns and of its sad turns (`style_vector` of those turns' audio).

`data` may also be a BEAT2 folder (`<stem>.npz` + `<stem>.wav`, read by
`dyadbot.corpus.iter_beat2`): one real speaker per clip, no listener. The mono recording is
generated as "A talks, B listens" and A's motion is scored against the recording's motion
(the speaker table only). Clip folders made by `dyadbot data` carry a clip.json
(`dyadbot.corpus.marker`): a speaker-only clip (BEAT2 converted) is scored as BEAT2 is, a
clip without real face data (Seamless Interaction) adds nothing to the face columns, and a
folder may mix them with two-person clips.
"""

from __future__ import annotations

import dataclasses
import hashlib
import sys
import tempfile
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from dyadbot.corpus.dataset import CorpusClip, LoadReport, iter_beat2, iter_clips
from dyadbot.corpus.marker import MARKER_FILE, PLAIN, ClipMarker, ClipMarkerError, read_marker
from dyadbot.errors import InputError
from dyadbot.evaluation import baselines as B
from dyadbot.evaluation.extractor import load_extractor
from dyadbot.evaluation.features import arm_elevation
from dyadbot.evaluation.metrics import Evaluator, Sample, align
from dyadbot.evaluation.results import (
    DyadMetrics,
    EvaluationResult,
    RoleMetrics,
    RowResult,
    RuleMetrics,
)
from dyadbot.evaluation.roles import ROLES
from dyadbot.evaluation.rules import emotion_frames
from dyadbot.motion import DyadMotion

MIN_CLIP_S = 2.0  # a shorter clip has no 32-frame window of a role to speak of
HIGH, LOW = "happy", "sad"  # the corpus's high- and low-arousal emotions


@dataclass
class EvalSettings:
    models: list[Path]
    data: Path
    train_data: Path | None = None
    seeds: int = 1
    seed: int = 0
    temperature: float = 1.0
    top_k: int = 0
    listener_scale: float | None = None  # None: the generator's default
    fgd: Path | None = None
    edit_clips: int = 6
    style_guidance: float | None = None  # of the emotion edit (None: the generator's default)
    style_strength: float | None = None  # of the emotion edit (None: the generator's default)
    words: bool = True
    cache: Path | None = None
    max_clips: int | None = None
    progress: bool = True

    def check(self) -> None:
        if self.seeds < 1:
            raise InputError(f"--seeds must be >= 1, got {self.seeds}")
        if self.seed < 0:
            raise InputError(f"--seed must be >= 0, got {self.seed}")
        if self.edit_clips < 0:
            raise InputError(f"--edit-clips must be >= 0, got {self.edit_clips}")
        from dyadbot.generator.engine import guidance_problem, strength_problem
        from dyadbot.generator.sampling import listener_scale_problem

        if self.style_guidance is not None and (problem := guidance_problem(self.style_guidance)):
            raise InputError(f"--style-guidance {problem}")
        if self.style_strength is not None and (problem := strength_problem(self.style_strength)):
            raise InputError(f"--style-strength {problem}")
        if self.max_clips is not None and self.max_clips < 1:
            raise InputError(f"--max-clips must be >= 1, got {self.max_clips}")
        if self.temperature < 0:
            raise InputError(f"--temperature must be >= 0, got {self.temperature:g}")
        if self.listener_scale is not None and (problem := listener_scale_problem(self.listener_scale)):
            raise InputError(f"--listener-scale {problem}")
        if self.cache is not None and self.cache.exists() and not self.cache.is_dir():
            raise InputError(f"--cache {self.cache} is a file; give a folder")


# --- inputs ----------------------------------------------------------------------------

def is_beat2_folder(folder: Path) -> bool:
    return any(p.with_suffix(".wav").is_file() for p in folder.glob("*.npz"))


def clip_audio(clip: CorpusClip) -> Path:
    """The recording a clip's motion goes with."""
    own = clip.folder / "audio.wav"
    if clip.roles == ("speaker",) and not own.is_file():  # BEAT2: <stem>.wav beside <stem>.npz
        return clip.folder / f"{clip.name}.wav"
    return own


def clip_marker(clip: CorpusClip) -> ClipMarker:
    """The clip's clip.json as a ClipMarker (`PLAIN` without one); a bad one is one line."""
    try:
        return read_marker(clip.folder, clip.motion.n_people)
    except ClipMarkerError as e:
        raise InputError(f"{clip.folder}: {e}") from None


def faceless_clips(clips: list[CorpusClip]) -> frozenset[str]:
    """Names of the clips whose clip.json says their face is not real data."""
    return frozenset(c.name for c in clips if (c.folder / MARKER_FILE).is_file()
                     and "face" not in clip_marker(c).parts)


def load_heldout(folder: Path, max_clips: int | None = None) -> list[CorpusClip]:
    """The held-out clips; a folder without a usable clip, a one-person corpus clip or a clip
    shorter than MIN_CLIP_S is an InputError (one line)."""
    if not folder.is_dir():
        raise InputError(f"--data {folder}: no such folder; give a held-out corpus folder made "
                         "by `dyadbot corpus synth` (other seed than the training corpus)")
    report = LoadReport()
    beat2 = is_beat2_folder(folder)
    clips = list((iter_beat2 if beat2 else iter_clips)(folder, report=report))
    if not clips:
        why = f" ({report.reasons[0]})" if report.reasons else ""
        raise InputError(f"--data {folder}: no usable clip folder (motion.npz + audio.wav + "
                         f"words.json){why}; give a folder made by `dyadbot corpus synth`")
    for i, c in enumerate(clips):
        marker = PLAIN if beat2 else clip_marker(c)
        if marker.speaker_only:
            clips[i] = c = dataclasses.replace(c, roles=("speaker",))
        elif c.motion.n_people != 2 and not beat2:
            raise InputError(f"{c.folder}: motion has {c.motion.n_people} person; evaluation "
                             "needs two-person clips (speaker and listener), or a clip.json "
                             "that marks the clip speaker-only (`dyadbot data beat2`)")
        if c.duration < MIN_CLIP_S:
            raise InputError(f"{c.folder}: clip is {c.duration:.2f} s long; evaluation needs "
                             f"clips of at least {MIN_CLIP_S:g} s")
    return clips[:max_clips] if max_clips else clips


@dataclass
class ModelEntry:
    path: Path
    model: object
    label: str
    variant: str


def open_models(paths: list[Path]) -> list[ModelEntry]:
    from dyadbot.generator import load_model

    out: list[ModelEntry] = []
    for p in paths:
        model = load_model(p)
        variant = str(model.manifest.transformer.get("variant", "full"))
        int8 = any(g.get("quantization", "none") != "none" for g in model.manifest.graphs.values())
        label = f"{variant} int8" if int8 else variant
        if any(e.label == label for e in out):
            label = f"{label} ({p.name})"
        out.append(ModelEntry(p, model, label, variant))
    return out


# --- generation ------------------------------------------------------------------------

class Generator:
    """Generates (and optionally caches) a model's motion for held-out clips."""

    def __init__(self, settings: EvalSettings):
        self.s = settings
        self._audio_keys: dict[Path, str] = {}
        self.seconds = 0.0  # spent in generate() (not counting cache hits)
        self.generated = 0

    def _key(self, entry: ModelEntry, clip: CorpusClip, seed: int, style_tag: str) -> str:
        h = hashlib.sha1()
        h.update((entry.path / "manifest.json").read_bytes())
        audio = clip_audio(clip)
        if audio not in self._audio_keys:
            self._audio_keys[audio] = hashlib.sha1(audio.read_bytes()).hexdigest()
        h.update(f"{self._audio_keys[audio]}|{seed}|{self.s.temperature}|{self.s.top_k}|"
                 f"{self.s.words}|{style_tag}|{self._edit_key() if style_tag else ''}"
                 f"{self._scale_key()}".encode())
        return h.hexdigest()[:20]

    def _guidance(self) -> float:
        from dyadbot.generator.engine import DEFAULT_STYLE_GUIDANCE

        g = self.s.style_guidance
        return DEFAULT_STYLE_GUIDANCE if g is None else g

    def _scale(self) -> float:
        from dyadbot.generator.sampling import DEFAULT_LISTENER_SCALE

        a = self.s.listener_scale
        return DEFAULT_LISTENER_SCALE if a is None else a

    def _scale_key(self) -> str:
        """The listener scale in a cache key ('' at 1, so older cached motion is found)."""
        return "" if self._scale() == 1.0 else f"|listener {self._scale()}"

    def _strength(self) -> float:
        from dyadbot.generator.engine import DEFAULT_STYLE_STRENGTH

        a = self.s.style_strength
        return DEFAULT_STYLE_STRENGTH if a is None else a

    def _edit_key(self) -> str:
        """The edit's settings in a cache key (guidance alone when the strength is 1, so
        motion cached before the strength existed is still found)."""
        a = self._strength()
        return f"{self._guidance()}" if a == 1.0 else f"{self._guidance()}|{a}"

    def motion(self, entry: ModelEntry, clip: CorpusClip, seed: int,
               style: np.ndarray | None = None, style_tag: str = "") -> DyadMotion:
        from dyadbot.generator import (
            GenerationSettings,
            SamplingSettings,
            generate,
            load_conversation,
        )

        cached = None
        if self.s.cache is not None:
            cached = self.s.cache / f"{clip.name}_{self._key(entry, clip, seed, style_tag)}.npz"
        if cached is None or not cached.is_file():
            conv = load_conversation(clip_audio(clip))
            if self.s.words and clip.words and any(clip.words):
                words = [list(w) for w in clip.words] + [None] * (2 - len(clip.words))
                conv = dataclasses.replace(conv, words=tuple(words))
            settings = GenerationSettings(SamplingSettings(self.s.temperature, self.s.top_k, seed,
                                                           self._scale()),
                                          style=style, style_guidance=self._guidance(),
                                          style_strength=self._strength())
            t0 = time.perf_counter()
            motion = generate(entry.model, conv, settings)
            self.seconds += time.perf_counter() - t0
            self.generated += 1
            if cached is not None:
                self.s.cache.mkdir(parents=True, exist_ok=True)
                motion.save(cached)
        else:
            motion = DyadMotion.load(cached)
        if clip.motion.n_people == 1:  # speaker-only data: A talked, B listened
            motion = motion.person(0)
        return align(motion, clip.motion.n_frames)


def _bar(total: int, desc: str, enabled: bool):
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit="clip", disable=not enabled, file=sys.stderr, leave=False)


# --- emotion editing -------------------------------------------------------------------

def emotion_audio(clips: list[CorpusClip], emotion: str) -> tuple[np.ndarray, int]:
    """Every turn of `emotion` in the clips, the speaker's own channel, end to end."""
    parts = []
    for c in clips:
        for p in range(c.motion.n_people):
            frames = emotion_frames(c.events, p, c.motion.n_frames, c.motion.fps).get(emotion)
            if frames is None:
                continue
            idx = np.flatnonzero(frames)
            runs = np.split(idx, np.flatnonzero(np.diff(idx) > 1) + 1) if idx.size else []
            for run in runs:
                a, b = (int(run[0] / c.motion.fps * c.sr), int((run[-1] + 1) / c.motion.fps * c.sr))
                parts.append(c.audio[p, a:b])
    sr = clips[0].sr
    return (np.concatenate(parts) if parts else np.zeros(0, np.float32)), sr


def speaker_elevation(motion: DyadMotion, masks: dict[str, np.ndarray],
                      frames: np.ndarray | None = None) -> np.ndarray:
    """Arm elevation (rad) of the speaker's frames (optionally only `frames` (2, T))."""
    out = []
    for p in range(motion.n_people):
        k = masks["speaker"][p] if frames is None else masks["speaker"][p] & frames[p]
        if k.any():
            out.append(arm_elevation(motion.poses[p][k]))
    return np.concatenate(out) if out else np.zeros(0)


def ground_truth_edit(ev: Evaluator) -> tuple[float, float]:
    """Mean speaker arm elevation (deg) in the held-out happy turns and sad turns."""
    means = []
    for emotion in (HIGH, LOW):
        vals = []
        for h in ev.held:
            m = h.motion
            per = [emotion_frames(h.clip.events, p, m.n_frames, m.fps).get(emotion, np.zeros(m.n_frames, bool))
                   for p in range(m.n_people)]
            vals.append(speaker_elevation(m, h.masks, np.stack(per)))
        v = np.concatenate(vals)
        means.append(float(np.degrees(v.mean())) if v.size else float("nan"))
    return means[0], means[1]


# --- the evaluation --------------------------------------------------------------------

def evaluate(settings: EvalSettings, note: Callable[[str], None] | None = None) -> EvaluationResult:
    settings.check()
    note = note or (lambda msg: warnings.warn(msg, stacklevel=2))
    extractor = load_extractor(settings.fgd)
    clips = load_heldout(settings.data, settings.max_clips)
    train = B.TrainMotion.load(settings.train_data) if settings.train_data else None
    entries = open_models(settings.models)
    ev = Evaluator(clips, extractor, faceless_clips(clips))
    seeds = list(range(settings.seed, settings.seed + settings.seeds))
    rows: list[RowResult] = []
    notes: list[str] = []

    def row(label, kind, desc, seed_samples, reference=False, used_seeds=(0,), seconds=float("nan")):
        scored = [ev.score(s, reference) for s in seed_samples]
        spk = RoleMetrics.average([x[0]["speaker"] for x in scored])
        lis = RoleMetrics.average([x[0]["listener"] for x in scored])
        dyad = DyadMetrics.average([x[1] for x in scored])
        rules = RuleMetrics.average([x[2] for x in scored])
        if len(seed_samples) > 1:
            var = ev.seed_variation(seed_samples)
            spk.var_seeds, lis.var_seeds = var["speaker"], var["listener"]
        per_seed = [{"speaker": dataclasses.asdict(x[0]["speaker"]),
                     "listener": dataclasses.asdict(x[0]["listener"]),
                     "dyad": dataclasses.asdict(x[1]), "rules": dataclasses.asdict(x[2])}
                    for x in scored] if len(scored) > 1 else []
        r = RowResult(label, kind, desc, list(used_seeds), spk, lis, dyad, rules, seconds, per_seed)
        rows.append(r)
        if settings.progress:
            print(f"scored {label}", file=sys.stderr)
        return r

    gt = row("ground truth", "reference",
             "held-out motion; Fréchet distances: first vs second half of every clip",
             [[Sample(h.motion, h.motion.speaking) for h in ev.held]], reference=True)
    gt.rules.edit_high_deg, gt.rules.edit_low_deg = ground_truth_edit(ev)
    gt.rules.edit_effect_deg = gt.rules.edit_high_deg - gt.rules.edit_low_deg
    row(f"ground truth shifted {B.SHIFT_S:g} s", "baseline", "held-out motion rolled in time",
        [[Sample(B.shifted(h.motion), h.motion.speaking) for h in ev.held]])
    if train is not None:
        pose, expr = B.mean_pose(train)
        row("mean pose", "baseline", f"rotation mean of {train.folder}",
            [[Sample(B.constant_motion(h.motion, pose, expr), h.motion.speaking) for h in ev.held]])
        rng = np.random.default_rng(settings.seed)
        rand = [B.random_clip(h.motion, train, rng) for h in ev.held]
        row("random training clip", "baseline", f"seeded draw from {train.folder}",
            [[Sample(m, m.speaking) for m in rand]])
    else:
        notes.append("no --train-data: the mean-pose and random-clip rows are left out")

    if entries:
        from dyadbot.evaluation.ceiling import vq_round_trip

        first = entries[0]
        row(f"VQ round trip ({first.label})", "baseline",
            f"held-out motion encoded and decoded by the VQ-VAEs of {first.path}",
            [[Sample(vq_round_trip(first.model, h.motion, h.masks["speaker"]), h.motion.speaking)
              for h in ev.held]])
    gen = Generator(settings)
    styles = _styles(entries, clips, settings, notes)
    for e in entries:
        t0, n0 = gen.seconds, gen.generated
        per_seed = []
        for seed in seeds:
            with _bar(len(clips), f"{e.label} seed {seed}", settings.progress) as bar:
                ms = []
                for c in clips:
                    ms.append(gen.motion(e, c, seed))
                    bar.update(1)
            per_seed.append([Sample(m, h.motion.speaking) for m, h in zip(ms, ev.held, strict=True)])
        seconds = (gen.seconds - t0) / (gen.generated - n0) if gen.generated > n0 else float("nan")
        r = row(e.label, "model", f"{e.path} (transformer variant {e.variant})", per_seed,
                used_seeds=seeds, seconds=seconds)
        if styles is not None:
            hi, lo = _edit(e, clips, ev, gen, styles, seeds[0], settings.progress)
            r.rules.edit_high_deg, r.rules.edit_low_deg, r.rules.edit_effect_deg = hi, lo, hi - lo
    for n in notes:
        note(n)
    return EvaluationResult(rows, str(settings.data), len(clips),
                            sum(c.duration for c in clips), extractor.description,
                            {"seeds": seeds, "temperature": settings.temperature,
                             "top_k": settings.top_k, "words": settings.words,
                             "edit_clips": min(settings.edit_clips, len(clips)),
                             "speaker_only": all(c.motion.n_people == 1 for c in clips),
                             "train_data": str(settings.train_data) if settings.train_data else None,
                             "models": [str(e.path) for e in entries]}, notes)


def _styles(entries, clips, settings, notes):
    """{model label: (high style, low style)} from the held-out happy / sad turns, or None."""
    if not entries or settings.edit_clips == 0 or all(c.motion.n_people == 1 for c in clips):
        return None  # speaker-only data has no emotion labels
    import soundfile as sf

    from dyadbot.generator import style_vector

    audio = {emo: emotion_audio(clips, emo) for emo in (HIGH, LOW)}
    short = [emo for emo, (y, sr) in audio.items() if y.size < 2 * sr]
    if short:
        notes.append(f"emotion editing left out: less than 2 s of {' and '.join(short)} turns in --data")
        return None
    out = {}
    with tempfile.TemporaryDirectory(prefix="dyadbot-eval-") as tmp:
        paths = {}
        for emo, (y, sr) in audio.items():
            paths[emo] = Path(tmp) / f"{emo}.wav"
            sf.write(paths[emo], y, sr)
        for e in entries:
            out[e.label] = (style_vector(e.model, paths[HIGH]), style_vector(e.model, paths[LOW]))
    return out


def _edit(e: ModelEntry, clips, ev: Evaluator, gen: Generator, styles, seed: int, progress: bool):
    """Mean speaker arm elevation (deg) over the edit clips with the high / low style."""
    n = min(len(clips), gen.s.edit_clips)
    out = []
    hi, lo = styles[e.label]
    for tag, style in (("high", hi), ("low", lo)):
        vals = []
        with _bar(n, f"{e.label} style {tag}", progress) as bar:
            for c, h in zip(clips[:n], ev.held[:n], strict=True):
                tagged = f"{tag}:{hashlib.sha1(style.tobytes()).hexdigest()[:12]}"
                m = gen.motion(e, c, seed, style, tagged)
                vals.append(speaker_elevation(m, h.masks))
                bar.update(1)
        v = np.concatenate(vals)
        out.append(float(np.degrees(v.mean())) if v.size else float("nan"))
    return out[0], out[1]


__all__ = ["ROLES", "EvalSettings", "evaluate", "load_heldout", "open_models"]
