"""Batches from worker processes (`--workers`): the same batches, so the same weights, as the
in-process path; workers seeded apart and reproducibly."""

from __future__ import annotations

import random

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from dyadbot.errors import InputError  # noqa: E402
from dyadbot.training import ddp  # noqa: E402
from dyadbot.training.batches import resolve_workers, step_batches  # noqa: E402
from dyadbot.training.config import load_config  # noqa: E402
from dyadbot.training.loop import BatchOrder, LoopSettings, train  # noqa: E402
from dyadbot.training.toy import toy_clips  # noqa: E402
from dyadbot.training.train_vqvae import vqvae_task  # noqa: E402

torch.set_num_threads(1)
CPU = torch.device("cpu")


class _Noisy(torch.utils.data.Dataset):
    """Items that draw from numpy's, python's and torch's global RNGs (a dataset that adds
    noise): what worker seeding is for."""

    def __len__(self) -> int:
        return 16

    def __getitem__(self, i):
        return {"i": torch.tensor(i), "np": torch.tensor(np.random.rand()),
                "py": torch.tensor(random.random()), "torch": torch.rand(())}


def _draws(seed: int):
    ds = _Noisy()
    order = BatchOrder(ds, 2, seed=0, env=ddp.DistEnv())
    return list(step_batches(ds, order, 0, 4, workers=2, prefetch=2, device=CPU, seed=seed))


def test_worker_seeding_is_reproducible_and_differs_between_workers():
    before = torch.get_rng_state()
    a, b = _draws(7), _draws(7)
    assert torch.equal(torch.get_rng_state(), before)  # the steps' global RNG is untouched
    for x, y in zip(a, b, strict=True):
        for k in x:
            assert torch.equal(x[k], y[k]), k
    # batches 0 and 1 come from workers 0 and 1, seeded apart
    for k in ("np", "py", "torch"):
        assert not torch.equal(a[0][k], a[1][k]), k
    assert not torch.equal(_draws(8)[0]["np"], a[0]["np"])
    # the indices are BatchOrder's, step by step, exactly as in-process
    ds = _Noisy()
    order = BatchOrder(ds, 2, seed=0, env=ddp.DistEnv())
    assert [x["i"].tolist() for x in a] == [order.indices(s) for s in range(4)]


def test_workers_train_the_same_weights_as_in_process(tmp_path):
    """--workers 2 vs the in-process path: every parameter and buffer equal, also resumed."""
    clips = toy_clips(3, 6.0, seed=22, audio=False)
    cfg = load_config("tiny", ["vq.optim.steps=12", "log_every=4", "val_every=1000",
                               "ckpt_every=6", "vq.dead_after=3"])
    runs = {}
    for workers in (0, 2):
        settings = LoopSettings.of(cfg, progress=False, workers=workers)
        runs[workers] = train(vqvae_task(cfg, clips, "listener_hands"), tmp_path / str(workers),
                              settings).model.state_dict()
    a, b = runs[0], runs[2]
    for k in a:
        assert torch.equal(a[k], b[k]), k
    assert int(b["quantizer.total_resets"]) > 0  # RNG-driven resets happened and matched
    # resuming with workers starts the loader at the checkpoint's step
    import shutil

    (tmp_path / "r" / "checkpoints").mkdir(parents=True)
    shutil.copy(tmp_path / "0" / "checkpoints" / "step_0000006.pt", tmp_path / "r" / "checkpoints")
    resumed = train(vqvae_task(cfg, clips, "listener_hands"), tmp_path / "r",
                    LoopSettings.of(cfg, progress=False, workers=2), resume=True)
    for k, v in resumed.model.state_dict().items():
        assert torch.equal(a[k], v), k


def test_default_workers():
    assert resolve_workers(None, CPU) == 0  # the in-process path, as before
    assert resolve_workers(3, CPU) == 3
    assert 1 <= resolve_workers(None, torch.device("cuda", 0)) <= 4
    with pytest.raises(InputError, match="--workers must be >= 0"):
        resolve_workers(-1, CPU)


def test_cli_run_options(tmp_path, capsys):
    """--workers and --precision reach the loop; a negative --workers is one line, exit 2."""
    import json

    from dyadbot.cli.main import main
    from dyadbot.training.toy import write_toy_corpus

    corpus = write_toy_corpus(tmp_path / "corpus", n=2, seconds=6.0, seed=32)
    args = ["train", "vqvae", "--stream", "listener_face", "--config", "tiny", "--data",
            str(corpus), "--steps", "4", "--no-progress", "--set", "val_every=1000"]
    rc = main([*args, "-o", str(tmp_path / "bad"), "--workers", "-1"])
    err = capsys.readouterr().err
    assert rc == 2 and err.startswith("error: --workers must be >= 0") and err.count("\n") == 1
    assert not (tmp_path / "bad").exists()
    rc = main([*args, "-o", str(tmp_path / "run"), "--workers", "1", "--precision", "bf16"])
    assert rc == 0, capsys.readouterr().err
    assert json.loads((tmp_path / "run" / "meta.json").read_text())["precision"] == "bf16"
