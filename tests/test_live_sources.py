"""Live audio input: the file source's pacing, devices and channels, the CLI's bad input."""

from __future__ import annotations

import time

import numpy as np
import pytest
import soundfile as sf
from live_helpers import SR, conversation

from dyadbot.cli.main import main
from dyadbot.live import devices as dev
from dyadbot.live.audio import AudioEnded, AudioInputError
from dyadbot.live.devices import InputDevice, find_device
from dyadbot.live.file_source import FileSource
from dyadbot.live.microphone import MicrophoneSource


def test_file_source_plays_in_real_time_in_order():
    x = conversation(1.0, [(0, 0.1, 0.9)])
    src = FileSource(samples=x, sr=SR, block_s=0.02)
    src.start()
    blocks = []
    try:
        while True:
            b = src.read(1.0)
            if b is not None:
                blocks.append(b)
    except AudioEnded:
        pass
    finally:
        src.stop()
    assert [b.first for b in blocks] == list(range(0, x.shape[1], 320))
    np.testing.assert_array_equal(np.concatenate([b.samples for b in blocks], axis=1), x)
    # each block is handed over when its last sample would have left a microphone, not before
    for b in blocks:
        assert b.captured == pytest.approx(src.origin + b.end / SR, abs=1e-9)
        assert b.delivered >= b.captured - 1e-4
    late = np.array([b.delivered - b.captured for b in blocks])
    assert np.median(late) < 0.01
    assert blocks[-1].delivered - src.origin == pytest.approx(1.0, abs=0.15)


def test_file_source_loops_and_checks_the_file(tmp_path):
    x = conversation(1.0, [(1, 0.2, 0.8)])
    p = tmp_path / "c.wav"
    sf.write(p, x.T, SR)
    src = FileSource(p, loops=3, speed=20.0)
    assert src.channels == 2 and src.duration_s == pytest.approx(3.0)
    src.start()
    n, t0 = 0, time.monotonic()
    with pytest.raises(AudioEnded):
        while True:
            b = src.read(1.0)
            n += 0 if b is None else b.n
    src.stop()
    assert n == 3 * x.shape[1] and time.monotonic() - t0 < 1.0
    sf.write(tmp_path / "short.wav", x[:, :800].T, SR)
    with pytest.raises(AudioInputError, match="only 0.05 s"):
        FileSource(tmp_path / "short.wav")
    with pytest.raises(AudioInputError, match="no such audio file"):
        FileSource(tmp_path / "none.wav")


DEVICES = [InputDevice(0, "HDA Intel PCH: ALC3246 Analog", "ALSA", 2, 44100.0, True),
           InputDevice(3, "USB Audio Device A", "ALSA", 1, 48000.0, False),
           InputDevice(4, "USB Audio Device B", "ALSA", 1, 48000.0, False)]


def test_devices_by_index_or_name():
    assert find_device("3", DEVICES).name == "USB Audio Device A"
    assert find_device("alc3246", DEVICES).index == 0
    assert find_device("usb audio device b", DEVICES).index == 4
    with pytest.raises(AudioInputError, match="matches 2 devices"):
        find_device("usb", DEVICES)
    with pytest.raises(AudioInputError, match="no input device has index 9"):
        find_device("9", DEVICES)
    with pytest.raises(AudioInputError, match="no audio input device found"):
        find_device("usb", [])
    with pytest.raises(AudioInputError, match="channel 2 does not exist"):
        MicrophoneSource([(DEVICES[1], 0), (DEVICES[1], 1)])


def test_two_microphones_are_aligned_into_blocks_of_both_people():
    """The callbacks of two devices (two clocks) become blocks with both people's samples."""
    src = MicrophoneSource([(DEVICES[1], 0), (DEVICES[2], 0)], block_s=0.01, max_skew_s=0.02)
    src._streams = []  # no PortAudio streams: the callbacks are driven by hand
    a, b = src._callback(3), src._callback(4)
    a(np.full((160, 1), 1.0, np.float32), 160, None, None)
    assert src.queue.get(0.01) is None  # B has not delivered yet
    b(np.full((160, 1), 2.0, np.float32), 160, None, None)
    blk = src.queue.get(0.01)
    assert blk.samples.shape == (2, 160) and blk.first == 0
    assert np.all(blk.samples[0] == 1.0) and np.all(blk.samples[1] == 2.0)
    for _ in range(5):  # A's clock runs ahead: its surplus beyond 20 ms is dropped
        a(np.full((160, 1), 1.0, np.float32), 160, None, None)
    b(np.full((160, 1), 2.0, np.float32), 160, None, None)
    blk = src.queue.get(0.01)
    assert blk.first == 160 and blk.n == 160 and src.dropped == 5 * 160 - 320


def test_devices_command_with_no_device_and_without_portaudio(capsys, monkeypatch):
    monkeypatch.setattr(dev, "input_devices", lambda: [])
    assert main(["devices"]) == 0
    assert "no audio input device found" in capsys.readouterr().out
    monkeypatch.undo()

    def broken():
        raise AudioInputError(dev.INSTALL_HINT)
    monkeypatch.setattr(dev, "sounddevice", broken)
    assert main(["devices"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "libportaudio2" in err[0]


def test_sounddevice_imports_with_portaudio_present():
    sd = dev.sounddevice()
    assert "PortAudio" in sd.get_portaudio_version()[1]
    assert isinstance(dev.input_devices(), list)  # possibly empty: no microphone here


@pytest.mark.parametrize("argv, message", [
    (["live", "--emulate"], "give one input"),
    (["live", "--emulate", "--input-file", "a.wav", "--device", "1"], "give one input"),
    (["live", "--input-file", "none.wav"], "no --port for desk-dxl, desk-sts"),
    (["live", "--emulate", "--input-file", "none.wav"], "no such audio file"),
    (["live", "--emulate", "--device", "no such mic"], "no"),
    (["live", "--emulate", "--input-file", "x.wav", "--robots", "desk-dxl,desk-dxl", "--port",
      "desk-dxl@2=/dev/ttyUSB0"], "names no seat"),  # two of one robot: told apart by seat
    (["live", "--emulate", "--input-file", "x.wav", "--port", "desk-dxl=/dev/nonexistent"], "does not exist"),
    (["live", "--emulate", "--input-file", "x.wav", "--delay-ms", "5"], "outside"),
    (["live", "--emulate", "--input-file", "x.wav", "--temperature", "hot"], "must be a number"),
])
def test_live_bad_input_is_one_line_exit_2(argv, message, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error:") and message in err[0], err
