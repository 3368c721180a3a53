"""Stopping a training run cleanly when a job scheduler asks: SIGTERM and SIGUSR1.

SLURM sends SIGTERM before it kills a preempted job (then SIGKILL after its grace time) and,
with `#SBATCH --signal=USR1@SECONDS`, SIGUSR1 that long before the time limit. While the
loop runs, `StopSignals` turns either signal into a request: the loop finishes the step it
is in, writes a checkpoint and raises `Preempted`; the CLI exits with `EXIT_PREEMPTED`
(75, EX_TEMPFAIL) so a job script can requeue the job, and the same command with `--resume`
continues exactly where it stopped. The previous handlers are put back when the loop ends
(however it ends). Under DDP the ranks agree each step (an all-reduce of the flag), so all
of them stop after the same step even when the signal reaches them at different times.
"""

from __future__ import annotations

import signal
import threading
from dataclasses import dataclass, field
from pathlib import Path

import torch
import torch.distributed as dist

from dyadbot.errors import DyadbotError

STOP_SIGNALS = (signal.SIGTERM, signal.SIGUSR1)
EXIT_PREEMPTED = 75  # sysexits.h EX_TEMPFAIL: a temporary failure, retrying will work


class Preempted(DyadbotError):
    """The run stopped on a signal after a checkpoint; rerun with --resume to continue."""

    def __init__(self, signal_name: str, step: int, total: int, checkpoint: Path | None):
        self.signal_name, self.step, self.total, self.checkpoint = signal_name, step, total, checkpoint
        super().__init__(f"stopped by {signal_name} after step {step} of {total}; checkpoint "
                         f"{checkpoint}; continue with the same command plus --resume")


@dataclass
class StopSignals:
    """Context manager: SIGTERM/SIGUSR1 set `received` instead of killing the process.

    Installs handlers only in the main thread (Python allows no other); elsewhere it does
    nothing and the signals keep their old meaning. Restores the old handlers on exit.
    """

    received: str | None = None  # name of the first stop signal that arrived
    _old: dict = field(default_factory=dict)

    def _handle(self, signum, frame) -> None:
        if self.received is None:
            self.received = signal.Signals(signum).name

    def __enter__(self) -> StopSignals:
        if threading.current_thread() is threading.main_thread():
            self._old = {sig: signal.signal(sig, self._handle) for sig in STOP_SIGNALS}
        return self

    def __exit__(self, *exc) -> None:
        for sig, old in self._old.items():
            signal.signal(sig, old)
        self._old = {}

    def agreed(self, world_size: int, device: torch.device) -> bool:
        """Whether any rank was asked to stop (every rank gets the same answer)."""
        if world_size <= 1:
            return self.received is not None
        flag = torch.tensor([0 if self.received is None else 1], device=device)
        dist.all_reduce(flag, op=dist.ReduceOp.MAX)
        if flag.item() and self.received is None:
            self.received = "a signal to another rank"
        return bool(flag.item())


def ignore_stop_signals() -> None:
    """In a data-loading worker: let the main process handle SIGTERM/SIGUSR1.

    A scheduler signals every process of the job; a worker killed by it would make the
    main process fail before it has written its checkpoint. The worker process is ours
    (the DataLoader starts it and ends it), so its handlers are changed for its lifetime.
    """
    for sig in STOP_SIGNALS:
        signal.signal(sig, signal.SIG_IGN)
