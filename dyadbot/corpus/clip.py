"""One synthetic clip: dialogue, backchannels, cues, rule events and both people's motion."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np

from dyadbot.audio import FeatureConfig, frame_count, frame_times
from dyadbot.audio.onset import onset_features
from dyadbot.audio.pitch import pitch_features
from dyadbot.audio.spectral import spectral_features
from dyadbot.corpus import cues
from dyadbot.corpus.dialogue import Dialogue, Turn, plan_dialogue
from dyadbot.corpus.events import Event
from dyadbot.corpus.identity import EMOTIONS, Identity
from dyadbot.corpus.motion_rules import MotionParams, Nod, PersonInput, person_motion
from dyadbot.corpus.reactions import (
    ReactionParams,
    choose_backchannels,
    choose_smiles,
    choose_strokes,
    space_nods,
    turn_at,
)
from dyadbot.corpus.speech import SR, speak_backchannel
from dyadbot.corpus.text import BACKCHANNELS
from dyadbot.corpus.turns import TurnTiming
from dyadbot.motion import DyadMotion

FPS = 30.0


@dataclass(frozen=True)
class RuleParams:
    """Every parameter of the corpus rules (stored in corpus.json)."""

    timing: TurnTiming = field(default_factory=TurnTiming)
    cues: cues.CueParams = field(default_factory=cues.CueParams)
    reactions: ReactionParams = field(default_factory=ReactionParams)
    motion: MotionParams = field(default_factory=MotionParams)

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class Clip:
    """A finished clip, ready to write."""

    name: str
    motion: DyadMotion
    audio: np.ndarray  # (2, N) float32 at 16 kHz, one channel per person
    words: tuple[list[dict], list[dict]]
    events: list[Event]


def clip_rng(seed: int, index: int) -> np.random.Generator:
    """The clip's own stream: independent of every other clip and of the job count."""
    return np.random.default_rng(np.random.SeedSequence([int(seed), int(index)]))


def _frames(a: float, b: float, n: int) -> tuple[int, int]:
    return max(0, int(np.floor(a * FPS))), min(n, int(np.ceil(b * FPS)) + 1)


def _masks(turns: tuple[Turn, ...], n: int) -> np.ndarray:
    """(2, T) own-turn frames."""
    m = np.zeros((2, n), bool)
    for t in turns:
        a, b = _frames(t.start, t.end, n)
        m[t.speaker, a:b] = True
    return m


def _emotion_track(turns: tuple[Turn, ...], n: int, person: int, mirror: float) -> np.ndarray:
    w = np.zeros((n, 3))
    w[:, 0] = 1.0
    for t in turns:
        a, b = _frames(t.start, t.end, n)
        onehot = np.eye(3)[EMOTIONS.index(t.emotion)]
        if t.speaker == person:
            w[a:b] = onehot
        else:
            w[a:b] = (1 - mirror) * np.eye(3)[0] + mirror * onehot
    return w


def build_clip(seed: int, index: int, seconds: float, identities: list[Identity],
               params: RuleParams) -> Clip:
    """Synthesise clip `index` of the corpus of `seed`."""
    rng = clip_rng(seed, index)
    pick = rng.choice(len(identities), 2, replace=False)
    people = (identities[int(pick[0])], identities[int(pick[1])])
    dialogue: Dialogue = plan_dialogue(rng, people, seconds, params.timing)
    turns = dialogue.turns
    n_samples = dialogue.turn_audio.shape[1]
    T = frame_count(n_samples, SR, FPS)
    cfg = FeatureConfig()
    ft = frame_times(T, FPS)
    own = _masks(turns, T)
    events: list[Event] = []

    def ev(time, person, kind, value, emotion, rule):
        role = "speaker" if turn_at(turns, person, time) is not None else "listener"
        events.append(Event(round(float(time), 4), int(person), role, kind, str(value), emotion, rule))

    # turn structure
    for i, t in enumerate(turns):
        ev(t.start, t.speaker, "turn_start", i, t.emotion, "turn_taking")
        ev(t.end, t.speaker, "turn_end", f"{t.end - t.start:.3f}", t.emotion, "turn_taking")
        for ph in t.phrases:
            ev(ph.start, t.speaker, "speech_onset", len(ph.words), t.emotion, "phrase")
            ev(ph.end, t.speaker, "phrase_end", "question" if ph.question else "statement", t.emotion, "phrase")

    # pass 1: the pitch of each person's turns alone, for the listener's cues
    pitch = [pitch_features(dialogue.turn_audio[p], SR, ft, cfg.f0_floor, cfg.f0_ceiling, cfg.f0_step)
             for p in (0, 1)]
    f0 = [pitch[p].log_f0[:, 0] for p in (0, 1)]
    voiced = [pitch[p].voiced[:, 0] > 0.5 for p in (0, 1)]
    spans = [[_frames(t.start, t.end, T) for t in turns if t.speaker == p] for p in (0, 1)]
    regions = [cues.low_pitch_regions(f0[p], voiced[p], spans[p], FPS, params.cues) for p in (0, 1)]
    for p in (0, 1):
        for onset, dur in regions[p]:
            k = turn_at(turns, p, onset)
            ev(onset, p, "low_pitch_region", f"{dur:.3f}", turns[k].emotion if k is not None else "neutral",
               "ward_tsukahara")

    # backchannels (vocal ones go onto the listener's channel)
    durations = {tok: max(speak_backchannel(tok, who).size for who in people) / SR for tok in BACKCHANNELS}
    audio = dialogue.turn_audio.copy()
    words: tuple[list[dict], list[dict]] = ([], [])
    for t in turns:
        for ph in t.phrases:
            words[t.speaker].extend({"word": w, "start": round(a, 4), "end": round(b, 4)} for w, a, b in ph.words)
    rp, mp = params.reactions, params.motion
    bcs = choose_backchannels(rng, turns, regions, people, durations, seconds - 0.05, rp)
    nods: list[list[tuple[Nod, tuple]]] = [[], []]
    for bc in bcs:
        emo = turns[bc.turn].emotion
        who = people[bc.listener]
        if bc.token is not None:
            y = speak_backchannel(bc.token, who)
            i0 = int(round(bc.time * SR))
            seg = y[: n_samples - i0]
            audio[bc.listener, i0:i0 + seg.size] += seg
            words[bc.listener].append({"word": bc.token, "start": round(bc.time, 4),
                                       "end": round(bc.time + seg.size / SR, 4)})
            ev(bc.time, bc.listener, "backchannel", bc.token, emo, "ward_tsukahara")
            if rng.random() < rp.backchannel_nod_share:
                nods[bc.listener].append((Nod(bc.time + rp.backchannel_nod_lag, who.nod_amplitude),
                                          (emo, "backchannel_nod")))
        else:
            ev(bc.time, bc.listener, "backchannel", "nod", emo, "ward_tsukahara")
            nods[bc.listener].append((Nod(bc.time + rp.nod_only_lag, who.nod_amplitude), (emo, "backchannel_nod")))
    np.clip(audio, -1.0, 1.0, out=audio)
    for w in words:
        w.sort(key=lambda d: (d["start"], d["end"]))

    # pass 2: energy and onset strength of the final channels
    loud, onset = [], []
    for p in (0, 1):
        spec = spectral_features(audio[p], SR, T, FPS, cfg.n_fft, cfg.n_mels, cfg.n_mfcc, cfg.fmin, cfg.fmax)
        energy = spec.energy[:, 0]
        loud.append(cues.loudness(energy, own[p]))
        onset.append(onset_features(audio[p], SR, T, FPS, cfg.onset_n_fft, cfg.onset_hop, cfg.onset_n_mels)[:, 0])

    # listener nods after the speaker's phrase ends; speaker nods on pitch accents
    for t in turns:
        q, who = 1 - t.speaker, people[1 - t.speaker]
        for ph in t.phrases:
            draw = rng.random()
            at = ph.end + who.nod_delay
            if draw < who.nod_rate and turn_at(turns, q, at) is None and at + 0.3 < seconds:
                nods[q].append((Nod(at, who.nod_amplitude), (t.emotion, "phrase_end_nod")))
    for p in (0, 1):
        who = people[p]
        for f in cues.pitch_accents(f0[p], voiced[p], own[p], FPS, params.cues):
            draw = rng.random()
            k = turn_at(turns, p, f / FPS)
            if k is not None and draw < rp.accent_nod_share * who.nod_rate:
                nods[p].append((Nod(f / FPS, mp.speaker_nod_scale * who.nod_amplitude), (turns[k].emotion, "pitch_accent_nod")))

    inputs = []
    for p in (0, 1):
        who = people[p]
        kept = [(n, tag) for n, tag in space_nods(nods[p], rp.min_nod_spacing) if 0.3 <= n.time <= seconds - 0.3]
        for n, (emo, rule) in kept:
            ev(n.time, p, "nod", f"{n.size:.4f}", emo, rule)
        strokes = choose_strokes(rng, onset[p], loud[p], own[p], turns, p, who, FPS, params.cues, mp, rp)
        for s in strokes:
            ev(s.time, p, "gesture_stroke", f"{s.size:.4f}", s.emotion, f"beat_gesture_{s.hand}")
        rises = cues.pitch_rises(f0[1 - p], voiced[1 - p], own[1 - p], FPS, params.cues)
        smiles = choose_smiles(rng, rises, turns, 1 - p, who, FPS, seconds, mp, rp)
        for s, k in smiles:
            ev(s.time, p, "smile", f"{s.size:.4f}", turns[k].emotion, "pitch_rise_smile")
        listening = own[1 - p] & ~own[p]
        inputs.append(PersonInput(who, FPS, loud[p], own[p], listening,
                                  _emotion_track(turns, T, p, mp.listener_mirror),
                                  strokes, [n for n, _ in kept], [s for s, _ in smiles]))
    motions = [person_motion(inp, mp, np.random.default_rng(rng.integers(2**63))) for inp in inputs]
    name = f"clip_{index:05d}"
    motion = DyadMotion(FPS, np.stack([m[0] for m in motions]), np.stack([m[1] for m in motions]),
                        np.zeros((2, T, 3)), np.zeros((2, 10)), own, (people[0].name, people[1].name),
                        source=f"dyadbot corpus synth seed={seed} {name}")
    return Clip(name, motion, audio, words, events)
