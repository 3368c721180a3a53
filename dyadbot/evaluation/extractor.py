"""The FGD feature extractor at evaluation time: an ONNX encoder, run with onnxruntime.

A folder holds `encoder.onnx` and `manifest.json` (written by `dyadbot train fgd --export`,
`dyadbot.training.fgd.export_extractor`); the shipped one is `dyadbot/models/fgd/`.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from dyadbot.errors import InputError

FORMAT = "dyadbot-fgd-extractor"
FORMAT_VERSION = 1
GRAPH_FILE = "encoder.onnx"
MANIFEST_FILE = "manifest.json"
SHIPPED = Path(__file__).resolve().parents[1] / "models" / "fgd"
HOW = "train and export one with `dyadbot train fgd --data CORPUS -o RUN --export DIR`"


class ExtractorError(InputError):
    """The FGD extractor folder is missing or unusable."""


@dataclass
class FgdExtractor:
    path: Path
    manifest: dict
    session: object
    window: int
    input_dim: int
    latent_dim: int

    def embed(self, windows: np.ndarray, batch: int = 256) -> np.ndarray:
        """(N, window, input_dim) raw 6D features → (N, latent_dim) float64."""
        windows = np.asarray(windows, dtype=np.float32)
        if windows.ndim != 3 or windows.shape[1:] != (self.window, self.input_dim):
            raise ExtractorError(f"{self.path}: windows must be (N, {self.window}, "
                                 f"{self.input_dim}), got {windows.shape}")
        out = [self.session.run(None, {"motion": windows[i:i + batch]})[0]
               for i in range(0, len(windows), batch)]
        return np.concatenate(out).astype(np.float64) if out else np.zeros((0, self.latent_dim))

    @property
    def description(self) -> str:
        t = self.manifest.get("training", {})
        c = t.get("corpus") or {}
        rec = self.manifest.get("reconstruction", {})
        return (f"{self.path.name}: {t.get('steps')} steps, seed {t.get('seed')}, corpus seed "
                f"{c.get('seed')} ({c.get('hours')} h); val reconstruction "
                f"{_fmt(rec.get('val_rec_rad'))} rad")


def _fmt(v) -> str:
    return "?" if v is None else f"{v:.3f}"


def load_extractor(folder: str | Path | None = None, threads: int = 1) -> FgdExtractor:
    import onnxruntime as ort

    root = Path(folder) if folder else SHIPPED
    mpath = root / MANIFEST_FILE
    if not mpath.is_file():
        raise ExtractorError(f"{root}: no FGD extractor here (no {MANIFEST_FILE}); {HOW}")
    try:
        m = json.loads(mpath.read_text(encoding="utf-8"))
        if m.get("format") != FORMAT:
            raise ValueError(f"format is {m.get('format')!r}, not {FORMAT!r}")
        window, dim, latent = int(m["window"]), int(m["input_dim"]), int(m["latent_dim"])
        graph = root / str(m["graph"])
    except (OSError, ValueError, KeyError, TypeError) as e:
        raise ExtractorError(f"{mpath}: not an FGD extractor manifest ({e}); {HOW}") from None
    if not graph.is_file():
        raise ExtractorError(f"{graph}: graph file is missing; {HOW}")
    opts = ort.SessionOptions()
    opts.log_severity_level = 3
    opts.intra_op_num_threads = threads
    try:
        sess = ort.InferenceSession(str(graph), opts, providers=["CPUExecutionProvider"])
    except Exception as e:  # onnxruntime raises its own types
        raise ExtractorError(f"{graph}: not a loadable ONNX graph ({' '.join(str(e).split())[:100]})") from None
    ins, outs = sess.get_inputs(), sess.get_outputs()
    if [a.name for a in ins] != ["motion"] or [a.name for a in outs] != ["feature"] \
            or ins[0].shape[-1] != dim or outs[0].shape[-1] != latent:
        raise ExtractorError(f"{graph}: inputs/outputs do not match {mpath}; {HOW}")
    return FgdExtractor(root, m, sess, window, dim, latent)
