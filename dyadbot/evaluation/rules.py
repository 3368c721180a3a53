"""Corpus-rule checks: does motion follow the timing rules the corpus was made with?

The synthetic corpus (docs/corpus.md) writes every rule event to events.csv, so the right
answer is known. Measured on any motion aligned with a held-out clip:

- **Listener nods after phrase ends** (rule `phrase_end_nod`: nod lowest 0.2–0.45 s after the
  speaker's phrase end). Nods are detected in the motion as peaks of the head-down pitch
  (`features.nod_signal`) with prominence ≥ `NOD_PROMINENCE` rad and a half-prominence width of
  0.1–0.6 s. *Hit rate*: share of the speaker's phrase ends followed by a detected nod of the
  listener within `NOD_WINDOW` s; *chance*: the same share for every listening frame of that
  person (what a nod rate alone gives); *delay*: median time from phrase end to that nod.
- **Speaker gestures on onsets** (rule `beat_gesture_*`: the stroke, the arms' fastest point,
  sits on an onset-strength peak of the speaker's voice). *Stroke lift*: the arms' largest
  angular speed within ±0.1 s of each stroke time of the ground truth, divided by that
  person's mean arm speed in their turns, averaged over strokes; *control*: the same at the
  stroke times moved 1 s later (> 1 only when the arms are simply busier around strokes).
- **Emotion editing** (happy strokes go up and open, sad ones low and closed): the mean arm
  elevation (`features.arm_elevation`) over the speaker's frames; the ground truth's effect is
  happy turns minus sad turns, a model's is the same clips generated with the style of
  happy speech minus with the style of sad speech (measured in `runner`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.signal import find_peaks

from dyadbot.corpus.events import Event

NOD_PROMINENCE = 0.04  # rad; the corpus's nods are 0.06–0.2 rad
NOD_WIDTH_S = (0.1, 0.6)
NOD_WINDOW = 0.8  # s after a phrase end
STROKE_HALF_WINDOW = 0.1  # s
CONTROL_SHIFT = 1.0  # s
MIN_SPEED = 1e-6  # rad/s: below this the arms do not move (rounding noise of a still pose)


def detect_nods(nod: np.ndarray, fps: float) -> np.ndarray:
    """Times (s) of nods in a (T,) head-down pitch signal."""
    nod = np.asarray(nod, float)
    if nod.size < 3:
        return np.zeros(0)
    idx, _ = find_peaks(nod, prominence=NOD_PROMINENCE, width=(NOD_WIDTH_S[0] * fps, NOD_WIDTH_S[1] * fps),
                        rel_height=0.5)
    return idx / fps


@dataclass
class NodTiming:
    hits: int = 0
    cues: int = 0
    chance_hits: int = 0
    chance_frames: int = 0
    delays: list[float] = field(default_factory=list)

    def add(self, phrase_ends: np.ndarray, nods: np.ndarray, listening: np.ndarray, fps: float) -> None:
        """phrase_ends: times (s) of the speaker's phrase ends; nods: the listener's detected
        nod times; listening: (T,) that person's listener frames."""
        nods = np.sort(np.asarray(nods, float))
        for t in np.asarray(phrase_ends, float):
            after = nods[(nods > t) & (nods <= t + NOD_WINDOW)]
            self.cues += 1
            if after.size:
                self.hits += 1
                self.delays.append(float(after[0] - t))
        frames = np.flatnonzero(listening) / fps
        if frames.size:
            nxt = np.append(nods, np.inf)[np.searchsorted(nods, frames, side="right")]  # next nod
            self.chance_hits += int(np.sum(nxt <= frames + NOD_WINDOW))
            self.chance_frames += frames.size

    @property
    def hit_rate(self) -> float:
        return self.hits / self.cues if self.cues else float("nan")

    @property
    def chance(self) -> float:
        return self.chance_hits / self.chance_frames if self.chance_frames else float("nan")

    @property
    def delay(self) -> float:
        return float(np.median(self.delays)) if self.delays else float("nan")


@dataclass
class StrokeLift:
    lifts: list[float] = field(default_factory=list)
    controls: list[float] = field(default_factory=list)

    def add(self, strokes: np.ndarray, speed: np.ndarray, turns: np.ndarray, fps: float) -> None:
        """strokes: times (s) of one person's strokes; speed: (T,) their arm speed; turns:
        (T,) their speaker frames."""
        speed = np.asarray(speed, float)
        norm = speed[np.asarray(turns, bool)].mean() if np.any(turns) else 0.0
        if norm <= MIN_SPEED:
            return
        half = int(round(STROKE_HALF_WINDOW * fps))
        T = speed.size
        for out, shift in ((self.lifts, 0.0), (self.controls, CONTROL_SHIFT)):
            for t in np.asarray(strokes, float) + shift:
                f = int(round(t * fps))
                if half <= f < T - half:
                    out.append(float(speed[f - half:f + half + 1].max() / norm))

    @property
    def lift(self) -> float:
        return float(np.mean(self.lifts)) if self.lifts else float("nan")

    @property
    def control(self) -> float:
        return float(np.mean(self.controls)) if self.controls else float("nan")


def event_times(events: tuple[Event, ...] | list[Event], kind: str, person: int,
                rule_prefix: str = "") -> np.ndarray:
    return np.array([e.time for e in events if e.kind == kind and e.person == person
                     and e.rule.startswith(rule_prefix)], float)


def emotion_frames(events, person: int, n_frames: int, fps: float) -> dict[str, np.ndarray]:
    """(T,) bool per emotion: the frames of `person`'s turns of that emotion (turn_start to
    the matching turn_end)."""
    out: dict[str, np.ndarray] = {}
    starts = sorted((e for e in events if e.kind == "turn_start" and e.person == person), key=lambda e: e.time)
    ends = sorted(e.time for e in events if e.kind == "turn_end" and e.person == person)
    for s in starts:
        end = next((t for t in ends if t >= s.time), None)
        if end is None:
            continue
        m = out.setdefault(s.emotion, np.zeros(n_frames, bool))
        m[int(round(s.time * fps)):int(round(end * fps)) + 1] = True
    return out
