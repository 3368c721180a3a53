"""The loop's batches: in-process (the default on CPU) or from prefetching worker processes.

Either way step s gets the batch of `BatchOrder.indices(s)` (seeded, sharded by the
DistributedSampler under DDP), collated by `default_collate`, so a run with `--workers N`
trains on exactly the batches of a run without: the same weights, bit for bit. With workers,
a `DataLoader` prepares the batches of the coming steps in N processes (`prefetch` batches
each ahead of the step being trained) and, on CUDA, copies them into pinned memory so the
copy to the GPU overlaps the step. One loader serves the whole run (steps start..total), so
its workers live as long as the run and are never restarted between epochs.

Worker seeding: torch seeds each worker's torch, python and numpy RNGs from a base seed
plus the worker's id, and the base seed is drawn from a generator of the run's own (seeded
by the run seed and the rank), never from the global RNG the steps use: the steps' random
numbers are those of the in-process path, and the workers' are the same in every run.
Datasets are deterministic per index anyway (the TrainTask contract); the seeding keeps any
randomness they add reproducible.
"""

from __future__ import annotations

import os
from collections.abc import Iterator

import torch
from torch.utils.data import DataLoader, Dataset, Sampler, default_collate

from dyadbot.errors import InputError
from dyadbot.training.preempt import ignore_stop_signals

MAX_AUTO_WORKERS = 4  # per GPU process, with --workers left out on CUDA


class StepBatches(Sampler):
    """The batch sampler of steps start..total-1: each step's indices from a BatchOrder."""

    def __init__(self, order, start: int, total: int):
        self.order, self.start, self.total = order, start, total

    def __len__(self) -> int:
        return max(0, self.total - self.start)

    def __iter__(self) -> Iterator[list[int]]:
        for step in range(self.start, self.total):
            yield self.order.indices(step)


def resolve_workers(workers: int | None, device: torch.device) -> int:
    """`--workers`: as given; left out, 0 on CPU (in-process, as always) and on CUDA
    min(4, this process's share of the cores it may use)."""
    if workers is not None:
        if workers < 0:
            raise InputError(f"--workers must be >= 0 (0: load batches in the training "
                             f"process), got {workers}")
        return workers
    if device.type != "cuda":
        return 0
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1
    per_process = cores // max(1, int(os.environ.get("LOCAL_WORLD_SIZE", "1")))
    return max(1, min(MAX_AUTO_WORKERS, per_process - 1))


def step_batches(dataset: Dataset, order, start: int, total: int, workers: int, prefetch: int,
                 device: torch.device, seed: int) -> Iterator:
    """The collated (CPU) batch of every step from `start` to `total`, in order."""
    if workers == 0:
        for step in range(start, total):
            yield default_collate([dataset[i] for i in order.indices(step)])
        return
    if prefetch < 1:
        raise InputError(f"prefetch must be >= 1 batch per worker, got {prefetch}")
    loader = DataLoader(dataset, batch_sampler=StepBatches(order, start, total),
                        num_workers=workers, collate_fn=default_collate,
                        pin_memory=device.type == "cuda", prefetch_factor=prefetch,
                        worker_init_fn=_init_worker,  # torch seeds the worker before
                        generator=torch.Generator().manual_seed(seed))
    yield from loader


def _init_worker(worker_id: int) -> None:
    """Leave stop signals to the main process (`preempt.ignore_stop_signals`)."""
    ignore_stop_signals()
