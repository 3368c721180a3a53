"""Every way a live run ends goes through a soft stop and torque off, read back from the
emulated servos: the audio input vanishing, a bus fault, SIGINT; and the onset latency,
measured end to end on the emulator."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import soundfile as sf
from bus_fixtures import assert_goals_safe, emulators, goal_ticks, robots, torque_states
from live_helpers import MODEL, SR, conversation, fast_live

from dyadbot.generator import load_model
from dyadbot.live.audio import AudioInputLost
from dyadbot.live.file_source import FileSource
from dyadbot.live.loop import run_live

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def model():
    return load_model(MODEL)


class VanishingSource(FileSource):
    """A microphone that is unplugged after `after_s`."""

    def __init__(self, samples, after_s: float):
        super().__init__(samples=samples, sr=SR)
        self.after_s = after_s

    def read(self, timeout: float = 0.1):
        if time.monotonic() - self.origin > self.after_s:
            raise AudioInputLost("no audio from the microphone(s) for 0.5 s (unplugged?)")
        return super().read(timeout)


def _all_off(emus) -> None:
    for name, e in emus.items():
        states = torque_states(e)
        assert states and not any(states.values()), f"{name}: torque still on at {states}"


def test_audio_input_vanishing_eases_to_rest_with_torque_off(model):
    rs = robots()
    with emulators(rs) as emus:
        report = run_live(VanishingSource(conversation(6.0, [(0, 0.2, 5.8)]), 2.0), model, rs,
                          {n: e.path for n, e in emus.items()}, options=fast_live())
        _all_off(emus)
        for r in rs:
            assert_goals_safe(goal_ticks(emus[r.name], r), r, 100.0)
    assert report.exit_code == 1 and "unplugged" in report.audio_error
    assert report.stop_reason.startswith("audio input lost")
    assert all(r.stop_mode == "rest" and not r.unanswered for r in report.robots.values())


def test_a_bus_fault_stops_both_robots_with_torque_off(model):
    rs = robots()
    with emulators(rs) as emus:
        def trip(buses):
            threading.Timer(1.5, lambda: emus["desk-sts"].trip(3)).start()
        report = run_live(FileSource(samples=conversation(6.0, [(1, 0.2, 5.8)]), sr=SR), model, rs,
                          {n: e.path for n, e in emus.items()}, options=fast_live(on_started=trip))
        _all_off(emus)
    assert report.exit_code == 1 and "desk-sts" in report.fault and "overload" in report.fault.lower()
    assert report.robots["desk-dxl"].stop_mode == "hold"  # the other robot was stopped too
    assert report.wall_s < 4.0


def test_sigint_eases_to_rest_and_turns_torque_off(tmp_path):
    wav = tmp_path / "talk.wav"
    sf.write(wav, conversation(12.0, [(0, 0.2, 5.0), (1, 5.5, 11.5)]).T, SR)
    rs = robots()
    with emulators(rs) as emus:
        cmd = [sys.executable, "-m", "dyadbot.cli.main", "live", "--input-file", str(wav), "--quiet",
               "--fault-after-ms", "600",  # emulators in this process: tolerate a busy machine
               *[a for n, e in emus.items() for a in ("--port", f"{n}={e.path}")]]
        p = subprocess.Popen(cmd, cwd=REPO, stderr=subprocess.PIPE, text=True,
                             env={**os.environ, "PYTHONPATH": str(REPO)})
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and not any(s.torque for s in emus["desk-dxl"].servos.values()):
            time.sleep(0.05)
        time.sleep(2.0)  # moving
        p.send_signal(signal.SIGINT)
        _, err = p.communicate(timeout=30)
        _all_off(emus)
    assert p.returncode == 130, err
    lines = [x for x in err.strip().splitlines() if x]
    assert lines[-1].startswith("stopped: interrupted (Ctrl-C)") and "torque is off" in lines[-1], err
    assert "Traceback" not in err


def test_onset_latency_end_to_end_on_the_emulator(model):
    """A distinct onset at a known sample; the first servo command of the first window made
    from audio containing it is timed as it leaves the streamer, and the split adds up."""
    audio = conversation(4.5, [(0, 0.2, 1.2)])
    n_onset = int(2.6 * SR)
    k = np.arange(int(0.08 * SR))
    audio[0, n_onset:n_onset + k.size] += (0.6 * np.sin(2 * np.pi * 180 * k / SR)
                                           * np.exp(-k / (0.03 * SR))).astype(np.float32)
    rs = robots()
    with emulators(rs) as emus:
        src = FileSource(samples=audio, sr=SR)
        report = run_live(src, model, rs, {n: e.path for n, e in emus.items()},
                          options=fast_live(onsets=(n_onset,)))
        sent = [t for t, _ in emus["desk-dxl"].servo(1).logs.goals]
    (n, parts), = report.onsets
    assert n == n_onset and parts is not None
    d = parts.as_ms()
    assert all(d[p] >= 0 for p in d), d
    assert d["total"] == pytest.approx(sum(v for p, v in d.items() if p != "total"), abs=0.05)
    # structure: the feature look-ahead is below one step + look-ahead + margin (+ a block)
    assert d["feature_lookahead"] <= (4 + 4) / 30 * 1e3 + 32 + 15
    assert 20 < d["total"] < 800, d
    # the command was really written: an accepted goal within a tick of the measured time
    answer = src.origin + n_onset / SR + parts.total
    assert min(abs(t - answer) for t in sent) < 0.02


def test_a_view_that_cannot_open_closes_the_buses_in_one_line_exit_2(tmp_path, monkeypatch, capsys):
    """`live --view` failing to open its window after the buses were opened and verified:
    the buses close (the bus process is gone, nothing armed) and the error is one line, exit 2."""
    import dyadbot.live.loop as loop
    from dyadbot.cli.main import main
    from dyadbot.errors import InputError

    opened, open_robots = [], loop.open_robots

    def spy(*args):
        opened.append(open_robots(*args))
        return opened[-1]

    def no_window(robots, note):
        raise InputError("--view: no window for you")

    monkeypatch.setattr(loop, "open_robots", spy)
    monkeypatch.setattr(loop, "open_viewer", no_window)
    wav = tmp_path / "talk.wav"
    sf.write(wav, conversation(2.0, [(0, 0.2, 1.8)]).T, SR)
    assert main(["live", "--input-file", str(wav), "--emulate", "--view", "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["error: --view: no window for you"], err
    assert len(opened) == 1 and opened[0].client.proc.poll() is not None  # the bus process has ended
    assert not opened[0].client.armed
