"""Preemption: SIGTERM / SIGUSR1 end a run after the current step with a checkpoint (exit
code 75 from the CLI), the old signal handlers come back, and --resume reaches exactly the
state of an uninterrupted run.

The signal is sent while a chosen step runs (by the step itself in-process; in the CLI test
by the test process while the child waits in that step), so no test depends on timing.
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import textwrap
import threading
from dataclasses import replace
from pathlib import Path

import pytest

torch = pytest.importorskip("torch")

from dyadbot.cli.main import main  # noqa: E402
from dyadbot.training import checkpoint as ck  # noqa: E402
from dyadbot.training.config import load_config  # noqa: E402
from dyadbot.training.curves import read_curve  # noqa: E402
from dyadbot.training.loop import LoopSettings, train  # noqa: E402
from dyadbot.training.preempt import EXIT_PREEMPTED, STOP_SIGNALS, Preempted, StopSignals  # noqa: E402
from dyadbot.training.toy import toy_clips, write_toy_corpus  # noqa: E402
from dyadbot.training.train_vqvae import vqvae_task  # noqa: E402

torch.set_num_threads(1)
ROOT = Path(__file__).resolve().parents[1]  # this checkout first, for child processes
STEPS = 30
OPTIONS = [f"vq.optim.steps={STEPS}", "log_every=5", "val_every=1000", "ckpt_every=1000",
           "vq.dead_after=3"]


@pytest.fixture(scope="module")
def clips():
    return toy_clips(3, 6.0, seed=23, audio=False)


def _signalled(task, at_step: int, sig: int):
    """`task` whose step number `at_step` (1-based) sends `sig` to this process."""
    seen = [0]

    def step(model, batch):
        seen[0] += 1
        if seen[0] == at_step:
            os.kill(os.getpid(), sig)
        return task.step(model, batch)
    return replace(task, step=step)


def _handlers():
    return {sig: signal.getsignal(sig) for sig in STOP_SIGNALS}


def _child_env() -> dict:
    path = os.pathsep.join(p for p in (str(ROOT), os.environ.get("PYTHONPATH")) if p)
    return {**os.environ, "PYTHONPATH": path, "OMP_NUM_THREADS": "1", "PYTHONWARNINGS": "ignore"}


def _equal_states(a, b) -> None:
    assert a.keys() == b.keys()
    for k in a:
        assert torch.equal(a[k], b[k]), k


@pytest.fixture(scope="module")
def straight(clips, tmp_path_factory):
    """The uninterrupted run (its weights and its train.csv) that every stopped-and-resumed
    run below must equal: one run for all of them."""
    cfg = load_config("tiny", OPTIONS)
    run_dir = tmp_path_factory.mktemp("straight")
    result = train(vqvae_task(cfg, clips, "speaker_body"), run_dir, LoopSettings.of(cfg, progress=False))
    return result.model.state_dict(), read_curve(run_dir / "train.csv")


@pytest.mark.parametrize(("sig", "at"), [(signal.SIGTERM, 12), (signal.SIGUSR1, 10)])
def test_signal_stops_after_the_step_and_resume_is_exact(sig, at, clips, straight, tmp_path):
    cfg = load_config("tiny", OPTIONS)
    settings = LoopSettings.of(cfg, progress=False)
    straight_state, a = straight

    before = _handlers()
    with pytest.raises(Preempted) as e:
        train(_signalled(vqvae_task(cfg, clips, "speaker_body"), at, sig), tmp_path / "b",
              settings)
    assert _handlers() == before  # put back, whatever they were
    assert (e.value.step, e.value.total, e.value.signal_name) == (at, STEPS, sig.name)
    assert [p.name for p in ck.all_checkpoints(tmp_path / "b")] == [f"step_{at:07d}.pt"]
    assert e.value.checkpoint == ck.latest(tmp_path / "b") and "--resume" in str(e.value)

    resumed = train(vqvae_task(cfg, clips, "speaker_body"), tmp_path / "b", settings, resume=True)
    _equal_states(straight_state, resumed.model.state_dict())
    b = read_curve(tmp_path / "b" / "train.csv")
    assert [r["step"] for r in a] == [r["step"] for r in b]
    # the logging interval the stop cut (steps 11-15 for a stop at 12) averages the steps
    # after the resume only; every other row is the straight run's
    cut = -(-at // 5) * 5 if at % 5 else None
    assert [r["loss"] for r in a if r["step"] != cut] == [r["loss"] for r in b if r["step"] != cut]


def test_handlers_are_restored_after_errors_and_untouched_off_the_main_thread(clips, tmp_path):
    cfg = load_config("tiny", ["vq.optim.steps=4", "val_every=1000"])
    task = vqvae_task(cfg, clips, "speaker_body")

    def failing(model, batch):
        raise RuntimeError("a step that fails")
    before = _handlers()
    with pytest.raises(RuntimeError, match="a step that fails"):
        train(replace(task, step=failing), tmp_path, LoopSettings.of(cfg, progress=False))
    assert _handlers() == before
    seen = {}

    def in_thread():
        with StopSignals() as s:
            seen["inside"] = _handlers()
            seen["received"] = s.received
    t = threading.Thread(target=in_thread)
    t.start()
    t.join()
    assert seen == {"inside": before, "received": None}


CHILD = textwrap.dedent("""
    # the CLI's `train vqvae`, whose step number STOP prints "waiting" and waits for a line
    import dataclasses, sys
    from dyadbot.cli.main import main
    from dyadbot.training import train_vqvae

    STOP, real = int(sys.argv[1]), train_vqvae.vqvae_task

    def task(*args, **kwargs):
        t, seen = real(*args, **kwargs), [0]

        def step(model, batch):
            seen[0] += 1
            if seen[0] == STOP:
                print("waiting", flush=True)
                sys.stdin.readline()
            return t.step(model, batch)
        return dataclasses.replace(t, step=step)

    train_vqvae.vqvae_task = task
    sys.exit(main(sys.argv[2:]))
""")


def test_cli_sigterm_mid_run_then_resume_equals_an_uninterrupted_run(tmp_path, capsys):
    corpus = write_toy_corpus(tmp_path / "corpus", n=3, seconds=6.0, seed=31)
    args = ["train", "vqvae", "--stream", "speaker_hands", "--config", "tiny", "--data",
            str(corpus), "--no-progress", "--steps", str(STEPS), "--threads", "1",
            *[x for o in OPTIONS[1:] for x in ("--set", o)]]
    script = tmp_path / "child.py"
    script.write_text(CHILD)
    env = _child_env()
    child = subprocess.Popen([sys.executable, str(script), "13", *args, "-o", str(tmp_path / "b")],
                             stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, text=True, env=env)
    try:
        assert child.stdout.readline() == "waiting\n"  # in step 13
        child.send_signal(signal.SIGTERM)  # handled before the step goes on
        child.stdin.write("\n")
        child.stdin.flush()
        out, err = child.communicate(timeout=300)  # a hang guard, not a timing check
    finally:
        child.kill()
    assert child.returncode == EXIT_PREEMPTED, err[-2000:]
    assert "stopped: stopped by SIGTERM after step 13 of 30" in err and "--resume" in err
    assert "Traceback" not in err and "speaker_hands: step" not in out
    assert [p.name for p in ck.all_checkpoints(tmp_path / "b")] == ["step_0000013.pt"]

    assert main([*args, "-o", str(tmp_path / "b"), "--resume"]) == 0
    assert main([*args, "-o", str(tmp_path / "a")]) == 0
    a, b = ck.load(tmp_path / "a"), ck.load(tmp_path / "b")
    assert a.step == b.step == STEPS
    _equal_states(a.model, b.model)
    assert a.optimizer["state"].keys() == b.optimizer["state"].keys()
    for k in a.optimizer["state"]:
        _equal_states(a.optimizer["state"][k], b.optimizer["state"][k])
    rows = [read_curve(tmp_path / d / "train.csv") for d in "ab"]
    assert [[r["loss"] for r in x if r["step"] != 15] for x in rows][0] == \
        [[r["loss"] for r in x if r["step"] != 15] for x in rows][1]
    capsys.readouterr()


DDP_CHILD = textwrap.dedent("""
    # `train vqvae` under torchrun; rank 1 alone sends itself SIGTERM in step 5
    import dataclasses, os, signal, sys
    from dyadbot.cli.main import main
    from dyadbot.training import train_vqvae

    real = train_vqvae.vqvae_task

    def task(*args, **kwargs):
        t, seen = real(*args, **kwargs), [0]

        def step(model, batch):
            seen[0] += 1
            if seen[0] == 5 and os.environ["RANK"] == "1":
                os.kill(os.getpid(), signal.SIGTERM)
            return t.step(model, batch)
        return dataclasses.replace(t, step=step)

    train_vqvae.vqvae_task = task
    sys.exit(main(sys.argv[1:]))
""")


@pytest.mark.slow
def test_torchrun_ranks_stop_together_when_one_is_signalled(tmp_path):
    corpus = write_toy_corpus(tmp_path / "corpus", n=3, seconds=6.0, seed=42)
    script = tmp_path / "child.py"
    script.write_text(DDP_CHILD)
    env = _child_env()
    cmd = [sys.executable, "-m", "torch.distributed.run", "--nproc_per_node", "2", "--standalone",
           str(script), "train", "vqvae", "--stream", "speaker_hands", "--config", "tiny",
           "--set", "ckpt_every=1000", "--data", str(corpus), "-o", str(tmp_path / "run"),
           "--steps", "20", "--device", "cpu", "--no-progress"]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=300, env=env)
    # rank 0 agrees (it saw no signal) and writes the checkpoint of step 5, the ranks exit
    # with 75, and torchrun, seeing the first one, ends the other and reports a failure
    assert proc.returncode != 0
    assert re.search(r"exitcode\s*:\s*75\b", proc.stderr), proc.stderr[-3000:]
    assert [p.name for p in ck.all_checkpoints(tmp_path / "run")] == ["step_0000005.pt"]
    assert len(ck.load(tmp_path / "run").rng) == 2
