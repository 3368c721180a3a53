"""DDP on CPU: `torchrun --nproc_per_node 2` runs the ordinary training command (gloo)."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

torch = pytest.importorskip("torch")

from dyadbot.training import checkpoint as ck  # noqa: E402
from dyadbot.training.toy import write_toy_corpus  # noqa: E402


@pytest.mark.slow
def test_torchrun_two_processes_on_cpu(tmp_path):
    corpus = write_toy_corpus(tmp_path / "corpus", n=3, seconds=6.0, seed=40)
    run_dir = tmp_path / "run"
    env = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONWARNINGS": "ignore"}
    cmd = [sys.executable, "-m", "torch.distributed.run", "--nproc_per_node", "2", "--standalone",
           "-m", "dyadbot.cli.main", "train", "vqvae", "--stream", "speaker_hands",
           "--config", "tiny", "--set", "ckpt_every=1000", "--data", str(corpus),
           "-o", str(run_dir), "--steps", "8", "--device", "cpu", "--no-progress"]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=120, env=env)
    assert proc.returncode == 0, proc.stderr[-3000:]
    files = ck.all_checkpoints(run_dir)
    assert [f.name for f in files] == ["step_0000008.pt"]  # one checkpoint, by rank 0 alone
    c = ck.load(files[0])
    assert len(c.rng) == 2  # both ranks' RNG states, for resuming
    assert json.loads((run_dir / "meta.json").read_text())["world_size"] == 2
    assert proc.stdout.count("speaker_hands: step 8") == 1  # only rank 0 reports
    assert not list(run_dir.glob("**/*.partial*"))


# The split transformer under torchrun (two stages, every parameter in DDP's graph, both
# ranks' RNG states, rank 0 alone reporting) is trained once, on a corpus of plain and
# marked clips: test_training_masking.py::test_torchrun_trains_the_split_transformer_on_a_mixed_corpus


def test_each_process_finds_its_gpu():
    """cuda:LOCAL_RANK among the node's GPUs, cuda:0 when a process sees only its own."""
    from dyadbot.errors import InputError
    from dyadbot.training.ddp import local_gpu

    assert local_gpu(3, 8) == 3
    assert local_gpu(3, 1) == 0  # SLURM --gpus-per-task=1
    with pytest.raises(InputError, match="LOCAL_RANK 3 but this process sees 2 GPUs"):
        local_gpu(3, 2)
