"""manifest.json of a model directory: what the runtime needs to know about the ONNX graphs.

Keys (format "dyadbot.model/1"; format_version 2 where a stream's code is a vector of FSQ
level indices, `code_dims` > 1 — decision 26 — and 3 where the transformer draws them from
a mixture head, `transformer.code_mixture` > 1 — decision 32 — so an older dyadbot refuses
it in one line instead of misreading it; one-code models stay version 1):
    format, format_version, created_with
    fps, window (frames per token), n_expr
    token_layout     {"order": [...], "tokens_per_step": 5, "frames_per_step": window}
    codebook_sizes   {stream: K}
    streams          {stream: {role, part, dim, layout, codebook_size, encoder, decoder,
                      [code_dims, quantizer]}}: codebook_size is the levels of each
                     number where code_dims (numbers a step, default 1) is given
    face             {graph, features, in_dim, dim, identities, lookahead} or absent
    transformer      whatever dyadbot.training.export_transformer reports, or absent
    graphs           {name: {file, inputs, outputs, parity_max_abs, quantization}}
    feature_config   dyadbot.audio.FeatureConfig.to_dict()
    feature_normalisation  dyadbot.audio.FeatureStats.to_dict() (or null without audio models)
    training         {checkpoints: {name: {step, kind, source}}, data: {...}, metrics: {...}}
    variance         {source, clips, cap, frames, report, streams: {stream: {centre, gain}}}
                     or absent: written by `dyadbot variance` (dyadbot.generator.variance)
Torch-free: the onnxruntime runtime reads it with `Manifest.load`.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path

from dyadbot.atomic import atomic_output
from dyadbot.errors import InputError

FORMAT = "dyadbot.model/1"
FORMAT_VERSION = 3  # the newest this dyadbot reads and writes
VECTOR_CODES_VERSION = 2  # the version that brought vector (FSQ) codes
MIXTURE_VERSION = 3  # the version that brought mixture heads for them (decision 32)
MANIFEST_FILE = "manifest.json"


@dataclass
class Manifest:
    fps: float
    window: int
    n_expr: int
    token_layout: dict
    codebook_sizes: dict[str, int] = field(default_factory=dict)
    streams: dict[str, dict] = field(default_factory=dict)
    graphs: dict[str, dict] = field(default_factory=dict)
    feature_config: dict | None = None
    feature_normalisation: dict | None = None
    face: dict | None = None
    transformer: dict | None = None
    training: dict = field(default_factory=dict)
    created_with: str = ""
    variance: dict | None = None

    @property
    def code_dims(self) -> dict[str, int]:
        """Numbers per code of each stream: 1 for a codebook's index, D for FSQ vectors."""
        return {s: int(v.get("code_dims", 1)) for s, v in self.streams.items()}

    @property
    def format_version(self) -> int:
        """The oldest format version that describes this model."""
        if int((self.transformer or {}).get("code_mixture", 1)) > 1:
            return MIXTURE_VERSION
        return VECTOR_CODES_VERSION if any(d > 1 for d in self.code_dims.values()) else 1

    def to_dict(self) -> dict:
        d = {"format": FORMAT, "format_version": self.format_version,
             "created_with": self.created_with,
             "fps": self.fps, "window": self.window, "n_expr": self.n_expr,
             "token_layout": self.token_layout, "codebook_sizes": self.codebook_sizes,
             "streams": self.streams, "graphs": self.graphs,
             "feature_config": self.feature_config,
             "feature_normalisation": self.feature_normalisation, "training": self.training}
        if self.face is not None:
            d["face"] = self.face
        if self.transformer is not None:
            d["transformer"] = self.transformer
        if self.variance is not None:
            d["variance"] = self.variance
        return d

    @classmethod
    def from_dict(cls, d: dict, where: str = MANIFEST_FILE) -> Manifest:
        try:
            if d.get("format") != FORMAT:
                raise ValueError(f"format is {d.get('format')!r}, expected {FORMAT!r}")
            if int(d["format_version"]) > FORMAT_VERSION:
                raise ValueError(f"format_version {d['format_version']} is newer than this "
                                 f"dyadbot reads ({FORMAT_VERSION}); upgrade dyadbot")
            m = cls(float(d["fps"]), int(d["window"]), int(d["n_expr"]), dict(d["token_layout"]),
                    {str(k): int(v) for k, v in d["codebook_sizes"].items()}, dict(d["streams"]),
                    dict(d["graphs"]), d.get("feature_config"), d.get("feature_normalisation"),
                    d.get("face"), d.get("transformer"), dict(d.get("training", {})),
                    str(d.get("created_with", "")), d.get("variance"))
            for name, g in m.graphs.items():
                if not isinstance(g, dict) or "file" not in g:
                    raise ValueError(f"graph {name!r} names no file")
        except (AttributeError, KeyError, TypeError, ValueError) as e:
            raise InputError(f"{where}: not a valid dyadbot model manifest ({e}); "
                             "re-export the model with `dyadbot export`") from None
        return m

    def save(self, folder: str | os.PathLike) -> Path:
        path = Path(folder) / MANIFEST_FILE
        with atomic_output(path) as tmp:
            tmp.write_text(json.dumps(self.to_dict(), indent=1) + "\n", encoding="utf-8")
        return path

    @classmethod
    def load(cls, folder: str | os.PathLike) -> Manifest:
        """Read MODEL_DIR/manifest.json (or a manifest file) and check its graph files exist."""
        p = Path(folder)
        path = p / MANIFEST_FILE if p.is_dir() else p
        if not path.is_file():
            raise InputError(f"{p}: no {MANIFEST_FILE}; give a model folder made by `dyadbot export`")
        try:
            data = json.loads(path.read_text(encoding="utf-8"))
        except (UnicodeDecodeError, json.JSONDecodeError) as e:
            raise InputError(f"{path}: not valid JSON ({e})") from None
        if not isinstance(data, dict):
            raise InputError(f"{path}: expected a JSON object")
        m = cls.from_dict(data, str(path))
        missing = [g["file"] for g in m.graphs.values() if not (path.parent / g["file"]).is_file()]
        if missing:
            raise InputError(f"{path.parent}: graph file(s) {', '.join(missing)} are missing; "
                             "re-export the model")
        return m
