"""The conversation's sound in the page, kept in sync with the timeline.

viser's core has no audio element, so the sound is an HTML `<audio>` element in one of the
panel's HTML blocks, its data inline (a `data:` URI of lossless FLAC: nothing is fetched).
The server publishes its clock — the timeline's time, whether it plays, its speed, a
sequence number — as data attributes of a second, hidden HTML block (`clock_html`),
rewritten at every play, pause, seek or speed change and twice a second while playing. A
small script, started by the first block's image `onload` handler (HTML blocks are
inserted as innerHTML, where `<script>` does not run), reads that clock every 50 ms,
extrapolates it from when it last changed, and moves the audio element: play or pause,
`playbackRate` = speed, and a seek when the sound is more than `SEEK_TOLERANCE` s off (or
any difference while paused). So the sound follows the timeline, not the other way round,
and every browser showing the page plays it.
"""

from __future__ import annotations

import base64
import io
import subprocess
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from dyadbot.view.errors import ViewError

AUDIO_SUFFIXES = (".wav", ".flac", ".ogg", ".mp3")
VIDEO_SUFFIXES = (".mp4", ".mkv", ".mov")  # as `sim.render.VIDEO_SUFFIXES` (a test keeps them equal)
PAGE_MAX_RATE = 24000  # Hz: the page's copy of the sound is resampled down to this (speech)
SEEK_TOLERANCE = 0.25  # s: a playing sound further than this from the timeline is moved
AUDIO_ID, CLOCK_ID, STATE_ID = "dyadbot-audio", "dyadbot-clock", "dyadbot-sound-state"
_PIXEL = "data:image/gif;base64,R0lGODlhAQABAIAAAAAAAP///yH5BAEAAAAALAAAAAABAAEAAAIBRAA7"


@dataclass(frozen=True, eq=False)
class SoundTrack:
    """A sound track as the page plays it: FLAC bytes, its length, channels and origin."""

    flac: bytes
    duration: float
    channels: int
    rate: int
    source: str

    @property
    def data_uri(self) -> str:
        return "data:audio/flac;base64," + base64.b64encode(self.flac).decode("ascii")

    def describe(self) -> str:
        layout = "stereo: A left, B right" if self.channels == 2 else f"{self.channels} channel(s)"
        return f"{self.source}, {self.duration:.1f} s, {layout}"


def load_sound(path: Path) -> SoundTrack:
    """A sound file (WAV, FLAC, OGG, MP3: libsndfile) as the page's track.

    Checked like `dyadbot.audio.io.load_audio` checks (the caps of `dyadbot.limits`, finite
    samples) but read with soundfile directly: importing `dyadbot.audio` pulls in
    scipy.signal, which alone takes about 2 s on a 2-core machine."""
    import soundfile as sf

    from dyadbot import limits

    p = Path(path)
    if not p.is_file():
        raise ViewError(f"{p}: no such sound file; check the path")
    if p.stat().st_size == 0:
        raise ViewError(f"{p}: the sound file is empty (0 bytes); re-export the recording")
    limits.check_total_bytes(p.stat().st_size, "the file", str(p), ViewError)
    try:
        info = sf.info(str(p))
        limits.check_sample_rate(info.samplerate, str(p), ViewError)
        limits.check_duration(info.frames / info.samplerate, str(p), ViewError)
        data, rate = sf.read(str(p), dtype="float32", always_2d=True)
    except ViewError:
        raise
    except Exception as e:  # libsndfile's errors are RuntimeError, TypeError, ...
        raise ViewError(f"{p}: cannot decode as sound ({' '.join(str(e).split())[:160]}); "
                        "convert it to WAV or FLAC") from None
    if data.shape[0] == 0:
        raise ViewError(f"{p}: contains no samples; re-export the recording")
    if not np.all(np.isfinite(data)):
        raise ViewError(f"{p}: contains NaN or infinite samples; re-export the recording")
    return encode(data.T, int(rate), p.name)


def encode(samples: np.ndarray, rate: int, source: str) -> SoundTrack:
    """(C, N) float samples → a FLAC `SoundTrack`, resampled down to PAGE_MAX_RATE."""
    import soundfile as sf

    data = np.atleast_2d(np.asarray(samples, dtype=np.float32))
    if rate > PAGE_MAX_RATE:
        import soxr

        data = np.ascontiguousarray(soxr.resample(data.T, rate, PAGE_MAX_RATE).T)
        rate = PAGE_MAX_RATE
    buf = io.BytesIO()
    sf.write(buf, np.clip(data.T, -1.0, 1.0), int(rate), format="FLAC", subtype="PCM_16")
    return SoundTrack(buf.getvalue(), data.shape[1] / rate, data.shape[0], int(rate), source)


def sound_of_video(path: Path) -> SoundTrack | None:
    """The sound track of a video (what `dyadbot demo` and `run --video` write), decoded with
    the ffmpeg that imageio-ffmpeg ships; None when the video has no sound."""
    import imageio_ffmpeg

    if not path.is_file() or path.stat().st_size == 0:
        raise ViewError(f"{path}: not a readable video file; check the path")
    with tempfile.TemporaryDirectory(prefix="dyadbot-view-") as tmp:
        out = Path(tmp) / "sound.flac"
        run = subprocess.run([imageio_ffmpeg.get_ffmpeg_exe(), "-v", "error", "-nostdin", "-i",
                              str(path), "-vn", "-map", "0:a:0?", "-c:a", "flac", str(out)],
                             capture_output=True, text=True, timeout=120)
        if run.returncode != 0 and "does not contain any stream" not in run.stderr:
            first = (run.stderr.strip().splitlines() or ["ffmpeg failed"])[-1]
            raise ViewError(f"{path}: cannot read its sound track ({first[:160]}); check the file")
        if not out.is_file() or out.stat().st_size == 0:
            return None
        track = load_sound(out)
    return SoundTrack(track.flac, track.duration, track.channels, track.rate,
                      f"{path.name} (its sound track)")


# --- the page's side ------------------------------------------------------------------------

def _sync_script() -> str:
    """JavaScript (no double quotes: it sits in an HTML attribute) that keeps the audio
    element on the published clock; installed once per page."""
    return (
        "if(!window.dyadbotSound){window.dyadbotSound={seq:null,t:0,at:0,playing:false,rate:1};"
        "setInterval(function(){var s=window.dyadbotSound,"
        f"c=document.getElementById('{CLOCK_ID}'),a=document.getElementById('{AUDIO_ID}'),"
        f"st=document.getElementById('{STATE_ID}');if(!c||!a)return;"
        "var d=c.dataset,now=performance.now()/1000;"
        "if(d.seq!==s.seq){s.seq=d.seq;s.t=parseFloat(d.t);s.at=now;s.playing=d.playing==='1';"
        "s.rate=parseFloat(d.rate)||1;}"
        "var t=s.t+(s.playing?(now-s.at)*s.rate:0),dur=isFinite(a.duration)?a.duration:1e9;"
        "a.muted=d.muted==='1';if(a.playbackRate!==s.rate)a.playbackRate=s.rate;"
        f"if(s.playing&&t<dur){{if(Math.abs(a.currentTime-t)>{SEEK_TOLERANCE})a.currentTime=t;"
        "if(a.paused){var p=a.play();if(p&&p.catch)p.catch(function(){if(st)st.textContent="
        "'the browser holds the sound back until you click the page once';});}"
        "else if(st)st.textContent='';}"
        "else{if(!a.paused)a.pause();if(Math.abs(a.currentTime-Math.min(t,dur))>0.04)"
        "a.currentTime=Math.min(t,dur);}a.dataset.target=t.toFixed(3);},50);}"
    )


def audio_html(track: SoundTrack) -> str:
    """The panel block holding the audio element (no controls: the timeline drives it), a
    line saying what it plays, and the image whose onload starts the sync script."""
    return (f'<audio id="{AUDIO_ID}" preload="auto" src="{track.data_uri}"></audio>'
            f'<div style="font-size:0.8em;opacity:0.8">Sound: {_escape(track.describe())}; '
            f'plays with the timeline. <span id="{STATE_ID}"></span></div>'
            f'<img alt="" width="1" height="1" style="display:none" src="{_PIXEL}" '
            f'onload="{_sync_script()}">')


def clock_html(seq: int, t: float, playing: bool, rate: float, muted: bool) -> str:
    """The hidden block that carries the server's clock to the sync script."""
    return (f'<div id="{CLOCK_ID}" data-seq="{seq}" data-t="{t:.4f}" '
            f'data-playing="{int(playing)}" data-rate="{rate:g}" data-muted="{int(muted)}" '
            'style="display:none"></div>')


def _escape(text: str) -> str:
    return text.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;").replace('"', "&quot;")
