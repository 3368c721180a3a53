"""Live: two people talking, two robots moving with them in real time.

Audio (microphones through PortAudio, or a file played at real-time pace) → causal voice
activity and turns → the chain generator one window step at a time (`LiveGenerator`) →
streaming retarget per robot → a bounded queue of goals per robot (`dyadbot.bus.feed`) →
the servo streamers. See docs/live.md.

    from dyadbot.live import FileSource, LiveOptions, run_live
    report = run_live(FileSource("talk.wav"), model, robots, ports, options=LiveOptions())
"""

from dyadbot.live.audio import AudioBlock, AudioInputError, AudioInputLost
from dyadbot.live.file_source import FileSource
from dyadbot.live.generator import LiveGenerator
from dyadbot.live.loop import LiveOptions, LiveReport, run_live

__all__ = ["AudioBlock", "AudioInputError", "AudioInputLost", "FileSource", "LiveGenerator",
           "LiveOptions", "LiveReport", "run_live"]
