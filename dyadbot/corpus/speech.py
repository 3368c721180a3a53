"""Speech from espeak-ng: one call per word, concatenated, so every word's timing is exact.

Each word is synthesised alone with fixed espeak-ng arguments (voice, -p pitch, -s speed,
-a amplitude) and trimmed of its silence; a phrase is its words with short gaps. The
intonation is ours: per word, the pitch is the speaker's base pitch plus the emotion's
shift, a pitch accent on stressed words (its height is the emotion's range), a declination
over the phrase, and a final drop on a statement's last word (a low-pitch region) or a rise
on a question's. Non-final words end in "," (espeak's continuation tune), the last word in
"." or "?". Identical arguments give identical samples, so results are cached per process.
"""

from __future__ import annotations

import io
import shutil
import subprocess
from concurrent.futures import ThreadPoolExecutor
from dataclasses import asdict, dataclass
from functools import lru_cache

import numpy as np

from dyadbot.audio import resample
from dyadbot.corpus.identity import Identity
from dyadbot.corpus.text import Token
from dyadbot.errors import InputError

SR = 16000
ESPEAK = "espeak-ng"


@dataclass(frozen=True)
class Prosody:
    """How an emotion changes a speaker's voice (espeak-ng pitch units 0..99)."""

    pitch_shift: int  # added to the base pitch
    accent: int  # added on stressed words: the pitch range
    final_drop: int  # subtracted on a statement's last word
    declination: float  # subtracted per word position in the phrase
    speed: float  # factor on words per minute
    loudness: float  # factor on amplitude
    word_gap: tuple[float, float]  # seconds between words (uniform)

    def to_dict(self) -> dict:
        return asdict(self)


# happy: higher, wider pitch and faster; sad: lower, flatter and slower (and quieter).
PROSODY = {
    "neutral": Prosody(0, 14, 14, 1.5, 1.0, 1.0, (0.03, 0.08)),
    "happy": Prosody(16, 26, 14, 1.5, 1.15, 1.1, (0.02, 0.06)),
    "sad": Prosody(-10, 5, 6, 0.7, 0.82, 0.85, (0.06, 0.12)),
}
PITCH_FLOOR = 34  # lower -p values reach the 75 Hz floor of the pitch tracker (octave errors)
STRESS_LOUDNESS = 1.25  # amplitude factor of a stressed word
BACKCHANNEL_LOUDNESS = 0.7


def espeak_path() -> str:
    """The espeak-ng executable, or a clear error telling the user to install it."""
    path = shutil.which(ESPEAK)
    if path is None:
        raise InputError("espeak-ng is not installed (needed to synthesise the corpus speech); "
                         "install it, e.g. `sudo apt-get install espeak-ng`, and run again")
    return path


@lru_cache(maxsize=1)
def _pool() -> ThreadPoolExecutor:
    return ThreadPoolExecutor(max_workers=4, thread_name_prefix="espeak")


@lru_cache(maxsize=8192)
def synth_word(text: str, voice: str, pitch: int, speed: int, amplitude: int) -> np.ndarray:
    """One word as float32 samples at 16 kHz, leading and trailing silence removed."""
    cmd = [espeak_path(), "-v", voice, "-p", str(pitch), "-s", str(speed), "-a", str(amplitude),
           "--stdout", text]
    try:
        res = subprocess.run(cmd, capture_output=True, check=True, timeout=60)
    except subprocess.CalledProcessError as e:
        msg = e.stderr.decode(errors="replace").strip().splitlines()[:1]
        raise InputError(f"espeak-ng failed on {text!r} with voice {voice}: "
                         f"{msg[0] if msg else e.returncode}; check the espeak-ng install") from None
    import soundfile as sf

    y, sr = sf.read(io.BytesIO(res.stdout), dtype="float32")
    y = resample(np.asarray(y, dtype=np.float32).reshape(-1), int(sr), SR)
    y = trim(y)
    y.setflags(write=False)
    return y


def trim(y: np.ndarray, win: int = 80, rel: float = 0.05) -> np.ndarray:
    """Cut silence at both ends: keep 5 ms windows whose RMS exceeds `rel` of the loudest."""
    n = y.size // win
    if n == 0:
        return y.copy()
    rms = np.sqrt(np.mean(y[: n * win].reshape(n, win) ** 2, axis=1))
    loud = np.flatnonzero(rms > rel * rms.max())
    if loud.size == 0:
        return y[:0].copy()
    return y[loud[0] * win:(loud[-1] + 1) * win].copy()


@dataclass(frozen=True)
class Spoken:
    """Synthesised words: samples and per-word (text, start, end) offsets in seconds."""

    samples: np.ndarray
    words: tuple[tuple[str, float, float], ...]
    pitches: tuple[int, ...]  # espeak -p used per word

    @property
    def duration(self) -> float:
        return self.samples.size / SR


def word_pitch(who: Identity, pros: Prosody, tok: Token, pos: int, last: bool,
               question: bool, jitter: float) -> int:
    """espeak-ng -p of one word (the intonation rule of the module docstring)."""
    p = who.pitch + pros.pitch_shift - pros.declination * pos + jitter
    if tok.stressed:
        p += pros.accent
    if last:
        p += pros.accent if question else -pros.final_drop
    return int(np.clip(round(p), PITCH_FLOOR, 99))


def speak_words(tokens: list[Token], who: Identity, emotion: str, loudness: float,
                question: bool, rng: np.random.Generator) -> Spoken:
    """Synthesise a phrase (the last token is its end) and join the words."""
    pros = PROSODY[emotion]
    speed = int(round(who.speed * pros.speed))
    calls = []
    for i, tok in enumerate(tokens):
        last = i == len(tokens) - 1
        p = word_pitch(who, pros, tok, i, last, question, float(rng.uniform(-2, 2)))
        amp = int(np.clip(round(100 * loudness * pros.loudness * (STRESS_LOUDNESS if tok.stressed else 1.0)), 10, 200))
        punct = ("?" if question else ".") if last else ","
        calls.append((tok.text + punct, who.voice, p, speed, amp))
    # espeak-ng runs as separate processes, so a few at once use the cores while we wait
    samples = list(_pool().map(lambda c: synth_word(*c), calls))
    parts, words, pitches, t = [], [], [], 0.0
    for i, (tok, y, call) in enumerate(zip(tokens, samples, calls, strict=True)):
        p = call[2]
        if i:
            gap = np.zeros(int(round(rng.uniform(*pros.word_gap) * SR)), np.float32)
            parts.append(gap)
            t += gap.size / SR
        parts.append(y)
        words.append((tok.text, t, t + y.size / SR))
        pitches.append(p)
        t += y.size / SR
    samples = np.concatenate(parts) if parts else np.zeros(0, np.float32)
    return Spoken(samples, tuple(words), tuple(pitches))


def speak_backchannel(text: str, who: Identity) -> np.ndarray:
    """A backchannel token in the listener's neutral voice, a little quieter."""
    amp = int(round(100 * BACKCHANNEL_LOUDNESS))
    return synth_word(text + ".", who.voice, who.pitch, who.speed, amp)
