"""Distributed data parallel through torchrun: the same command on one or many processes.

`torchrun --nproc_per_node N [--nnodes M ...] -m dyadbot.cli.main train ...` sets WORLD_SIZE,
RANK and LOCAL_RANK; `setup()` then joins the process group (nccl on CUDA, gloo on CPU).
Without those variables everything runs in one process. Only rank 0 writes files.
"""

from __future__ import annotations

import contextlib
import os
from dataclasses import dataclass

import torch
import torch.distributed as dist
from torch import nn

from dyadbot.errors import InputError


@dataclass(frozen=True)
class DistEnv:
    rank: int = 0
    local_rank: int = 0
    world_size: int = 1
    device: torch.device = torch.device("cpu")
    backend: str = ""

    @property
    def is_main(self) -> bool:
        return self.rank == 0

    @property
    def distributed(self) -> bool:
        return self.world_size > 1


def pick_device(name: str, local_rank: int = 0) -> torch.device:
    """'auto' → the local GPU if there is one, else CPU; or 'cpu' / 'cuda' / 'cuda:N'."""
    if name == "auto":
        name = "cuda" if torch.cuda.is_available() else "cpu"
    if name.startswith("cuda"):
        if not torch.cuda.is_available():
            raise InputError(f"--device {name}: no CUDA GPU is available here; use --device cpu")
        if ":" in name:
            return torch.device(name)
        return torch.device(f"cuda:{local_gpu(local_rank, torch.cuda.device_count())}")
    if name != "cpu":
        raise InputError(f"--device {name!r}: use auto, cpu, cuda or cuda:N")
    return torch.device("cpu")


def local_gpu(local_rank: int, visible: int) -> int:
    """The GPU index of a process: its LOCAL_RANK among the node's GPUs, or 0 when the job
    scheduler shows each process only its own GPU (SLURM's --gpus-per-task)."""
    if local_rank < visible:
        return local_rank
    if visible == 1:
        return 0
    raise InputError(f"LOCAL_RANK {local_rank} but this process sees {visible} GPUs; start one "
                     "process per GPU (torchrun --nproc_per_node = GPUs per node) and let each "
                     "see all of its node's GPUs, or only its own one")


def setup(device: str = "auto") -> DistEnv:
    """Join the process group when launched by torchrun (WORLD_SIZE > 1)."""
    world = int(os.environ.get("WORLD_SIZE", "1"))
    rank = int(os.environ.get("RANK", "0"))
    local = int(os.environ.get("LOCAL_RANK", "0"))
    dev = pick_device(device, local)
    if world <= 1:
        return DistEnv(0, 0, 1, dev, "")
    backend = "nccl" if dev.type == "cuda" else "gloo"
    if dev.type == "cuda":
        torch.cuda.set_device(dev)
    if not dist.is_initialized():
        dist.init_process_group(backend=backend, init_method="env://")
    return DistEnv(rank, local, world, dev, backend)


def teardown(env: DistEnv) -> None:
    """Leave the process group once every rank is done: a rank that destroyed its group
    while rank 0 was still writing the last checkpoint aborted at exit now and then
    ("terminate called without an active exception", 1 run in 6 of the torchrun test)."""
    if env.distributed and dist.is_initialized():
        with contextlib.suppress(RuntimeError):  # a rank already gone: nothing to wait for
            dist.barrier()
        dist.destroy_process_group()


def wrap(model: nn.Module, env: DistEnv) -> nn.Module:
    """DDP around `model` when distributed (buffers are kept in sync by the model itself)."""
    if not env.distributed:
        return model
    ids = [env.device.index] if env.device.type == "cuda" else None
    return nn.parallel.DistributedDataParallel(model, device_ids=ids, broadcast_buffers=False)


def unwrap(model: nn.Module) -> nn.Module:
    return model.module if isinstance(model, nn.parallel.DistributedDataParallel) else model


def mean_across(values: dict[str, float], env: DistEnv) -> dict[str, float]:
    """Average scalar metrics over ranks (identity on one process)."""
    if not env.distributed or not values:
        return values
    keys = sorted(values)
    t = torch.tensor([values[k] for k in keys], dtype=torch.float64, device=env.device)
    dist.all_reduce(t)
    t /= env.world_size
    return dict(zip(keys, t.tolist(), strict=True))


def gather_objects(obj, env: DistEnv) -> list:
    """Every rank's `obj`, in rank order (a one-item list on one process)."""
    if not env.distributed:
        return [obj]
    out = [None] * env.world_size
    dist.all_gather_object(out, obj)
    return out


def barrier(env: DistEnv) -> None:
    if env.distributed:
        dist.barrier()
