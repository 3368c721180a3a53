"""Audio input devices through PortAudio (`sounddevice`): list them, pick one by name or index.

PortAudio is a system library (Debian: `apt-get install libportaudio2`); without it
`sounddevice` cannot load and every function here raises one clear `AudioInputError`.
"""

from __future__ import annotations

from dataclasses import dataclass

from dyadbot.live.audio import AudioInputError

INSTALL_HINT = ("PortAudio is not installed, so no microphone can be opened; install it "
                "(Debian/Ubuntu: sudo apt-get install libportaudio2), or play a recording "
                "with --input-file")


def sounddevice():
    """The `sounddevice` module, or one clear line when it or PortAudio is missing."""
    try:
        import sounddevice as sd
    except ModuleNotFoundError:
        raise AudioInputError("the Python package sounddevice is not installed "
                              "(pip install sounddevice)") from None
    except OSError:  # sounddevice raises OSError when the PortAudio library cannot be found
        raise AudioInputError(INSTALL_HINT) from None
    return sd


@dataclass(frozen=True)
class InputDevice:
    index: int
    name: str
    host_api: str
    channels: int  # input channels
    default_sr: float
    default: bool

    def format(self) -> str:
        mark = "*" if self.default else " "
        return (f"{mark}{self.index:3d}  {self.name}  ({self.host_api}, {self.channels} input "
                f"channel{'s' if self.channels != 1 else ''}, {self.default_sr:g} Hz)")


def input_devices() -> list[InputDevice]:
    """Every device with at least one input channel (possibly none)."""
    sd = sounddevice()
    try:
        devices = sd.query_devices()
        apis = sd.query_hostapis()
        default_in = sd.default.device[0] if sd.default.device else -1
    except sd.PortAudioError as e:
        raise AudioInputError(f"PortAudio could not list the audio devices ({e})") from None
    out = []
    for i, d in enumerate(devices):
        if int(d.get("max_input_channels", 0)) < 1:
            continue
        api = apis[d["hostapi"]]["name"] if 0 <= d.get("hostapi", -1) < len(apis) else "?"
        out.append(InputDevice(i, str(d["name"]), api, int(d["max_input_channels"]),
                               float(d.get("default_samplerate", 0.0)), i == default_in))
    return out


def find_device(spec: str, devices: list[InputDevice]) -> InputDevice:
    """A device by index (`3`) or by a case-insensitive part of its name (`usb`)."""
    if not devices:
        raise AudioInputError("no audio input device found (`dyadbot devices` lists them); plug "
                              "in a microphone, or play a recording with --input-file")
    text = spec.strip()
    if text.lstrip("-").isdigit():
        k = int(text)
        for d in devices:
            if d.index == k:
                return d
        raise AudioInputError(f"--device {spec}: no input device has index {k}; inputs are "
                              f"{', '.join(str(d.index) for d in devices)} (`dyadbot devices`)")
    hits = [d for d in devices if text.lower() in d.name.lower()]
    exact = [d for d in hits if d.name.lower() == text.lower()]
    if len(exact) == 1:
        return exact[0]
    if len(hits) == 1:
        return hits[0]
    if not hits:
        raise AudioInputError(f"--device {spec!r}: no input device's name contains it; see "
                              "`dyadbot devices`")
    raise AudioInputError(f"--device {spec!r} matches {len(hits)} devices ("
                          f"{'; '.join(f'{d.index}: {d.name}' for d in hits[:4])}); give its index")
