"""Small files in the published layouts of Seamless Interaction and BEAT2, made by the tests.

Seamless: one participant = `<id>.npz` (the `smplh:*` arrays at 30 Hz plus a few of the other
keys, one of them an object array as newer releases have), `<id>.wav` (48 kHz mono) and
`<id>.json` (`metadata:transcript`, `metadata:vad`); a webdataset shard holds them as flat
tar members `<id>.npz|json|wav|mp4`. BEAT2: `<id>.npz` (SMPL-X `poses`, FLAME `expressions`,
`trans`, `betas`, `mocap_frame_rate`), a 16 kHz wav and a Praat TextGrid.
"""

from __future__ import annotations

import io
import json
import tarfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import soundfile as sf

FPS = 30
SEAMLESS_SR = 48000


@dataclass
class Participant:
    """One synthetic Seamless participant and the values it was made from."""

    file_id: str
    frames: int
    seed: int = 0
    invalid: list[tuple[int, int]] = field(default_factory=list)  # [start, end) frame runs
    vad: list[tuple[float, float]] = field(default_factory=lambda: [(1.0, 4.0), (6.0, 9.0)])
    audio_seconds: float | None = None  # default: frames / 30
    wav_subtype: str = "PCM_16"

    def arrays(self) -> dict[str, np.ndarray]:
        rng = np.random.default_rng(self.seed)
        T = self.frames
        t = np.arange(T)[:, None, None] / FPS
        body = 0.2 * np.sin(2 * np.pi * 0.5 * t + rng.uniform(0, 6, (1, 21, 3))) + rng.normal(0, 0.1, (1, 21, 3))
        left = 0.3 * np.sin(2 * np.pi * 0.7 * t + rng.uniform(0, 6, (1, 15, 3)))
        right = 0.3 * np.sin(2 * np.pi * 0.9 * t + rng.uniform(0, 6, (1, 15, 3)))
        orient = np.tile([np.pi, 0.0, 0.0], (T, 1))  # facing the camera, as a monocular fit gives
        valid = np.ones(T, bool)
        for a, b in self.invalid:
            valid[a:b] = False
            body[a:b] = 0.0  # what an estimator leaves in a lost frame
        latent = np.empty(3, dtype=object)
        latent[:] = [np.zeros(2), "x", None]
        return {
            "smplh:global_orient": orient.astype(np.float32),
            "smplh:body_pose": body.astype(np.float32),
            "smplh:left_hand_pose": left.astype(np.float32),
            "smplh:right_hand_pose": right.astype(np.float32),
            "smplh:translation": np.tile([0.0, 0.1, 2.5], (T, 1)).astype(np.float32),
            "smplh:is_valid": valid,
            "movement:expression": rng.normal(0, 1, (T, 128)).astype(np.float32),
            "movement:is_valid": np.ones((T, 1), bool),
            "movement:frame_latent": latent,  # an object array: must never be touched
            "boxes_and_keypoints:keypoints": np.zeros((T, 133, 3), np.float32),
        }

    def npz_bytes(self) -> bytes:
        buf = io.BytesIO()
        np.savez_compressed(buf, **self.arrays())
        return buf.getvalue()

    def wav_bytes(self) -> bytes:
        seconds = self.frames / FPS if self.audio_seconds is None else self.audio_seconds
        n = int(round(seconds * SEAMLESS_SR))
        t = np.arange(n) / SEAMLESS_SR
        voiced = np.zeros(n, bool)
        for a, b in self.vad:
            voiced |= (t >= a) & (t < b)
        x = (0.3 * np.sin(2 * np.pi * (180 + 40 * self.seed) * t) * voiced + 0.001 * np.sin(2 * np.pi * 50 * t))
        buf = io.BytesIO()
        sf.write(buf, x.astype(np.float32), SEAMLESS_SR, subtype=self.wav_subtype, format="WAV")
        return buf.getvalue()

    def json_bytes(self) -> bytes:
        segments = []
        for a, b in self.vad:
            words = [{"word": f"word{k}", "start": round(a + 0.5 * k, 3), "end": round(a + 0.5 * k + 0.4, 3),
                      "score": 0.9} for k in range(int((b - a) / 0.5))]
            words.append({"word": "untimed", "start": None, "end": None})
            segments.append({"start": a, "end": b, "transcript": " ".join(w["word"] for w in words),
                             "words": words})
        data = {"id": self.file_id, "metadata:transcript": segments,
                "metadata:vad": [{"start": a, "end": b} for a, b in self.vad]}
        return json.dumps(data).encode()

    def members(self) -> dict[str, bytes]:
        return {"npz": self.npz_bytes(), "json": self.json_bytes(), "wav": self.wav_bytes()}


def write_folder(folder: Path, people: list[Participant]) -> Path:
    """The extracted layout: `<id>.npz`, `<id>.wav`, `<id>.json` side by side."""
    folder.mkdir(parents=True, exist_ok=True)
    for p in people:
        for ext, data in p.members().items():
            (folder / f"{p.file_id}.{ext}").write_bytes(data)
    return folder


def write_shard(path: Path, people: list[Participant], corrupt: dict[str, bytes] | None = None) -> Path:
    """A webdataset shard: flat members `<id>.npz|json|wav|mp4`; `corrupt` replaces named members."""
    path.parent.mkdir(parents=True, exist_ok=True)
    corrupt = corrupt or {}
    with tarfile.open(path, "w") as tar:
        for p in people:
            parts = {**p.members(), "mp4": b"\x00\x00\x00\x18ftypmp42" + bytes(200)}
            for ext in ("npz", "json", "mp4", "wav"):
                name = f"{p.file_id}.{ext}"
                data = corrupt.get(name, parts[ext])
                info = tarfile.TarInfo(name)
                info.size = len(data)
                info.mtime = 0
                tar.addfile(info, io.BytesIO(data))
    return path


# --- BEAT2 ------------------------------------------------------------------------------------

def beat2_arrays(frames: int, seed: int = 0) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    t = np.arange(frames)[:, None] / FPS
    poses = 0.2 * np.sin(2 * np.pi * 0.4 * t + rng.uniform(0, 6, (1, 165)))
    return {"poses": poses.astype(np.float32), "expressions": rng.normal(0, 0.3, (frames, 100)),
            "trans": np.zeros((frames, 3)), "betas": np.zeros(300, np.float32),
            "model": np.array("smplx2020"), "gender": np.array("neutral"),
            "mocap_frame_rate": np.array(30, np.int32)}


def textgrid(words: list[tuple[str, float, float]], total: float) -> str:
    """A long-format Praat TextGrid with one interval tier "words" (pauses as empty intervals)."""
    cells, t = [], 0.0
    for text, a, b in words:
        if a > t:
            cells.append(("", t, a))
        cells.append((text, a, b))
        t = b
    if t < total:
        cells.append(("", t, total))
    lines = ['File type = "ooTextFile"', 'Object class = "TextGrid"', "", "xmin = 0", f"xmax = {total}",
             "tiers? <exists>", "size = 1", "item []:", "    item [1]:", '        class = "IntervalTier"',
             '        name = "words"', "        xmin = 0", f"        xmax = {total}",
             f"        intervals: size = {len(cells)}"]
    for k, (text, a, b) in enumerate(cells, 1):
        lines += [f"        intervals [{k}]:", f"            xmin = {a}", f"            xmax = {b}",
                  f'            text = "{text}"']
    return "\n".join(lines) + "\n"


def write_beat2(folder: Path, stem: str, frames: int, words: list[tuple[str, float, float]] | None,
                audio_extra: float = 0.5, release: bool = False) -> Path:
    """One BEAT2 recording, flat (`<stem>.npz/.wav/.TextGrid`) or in the release's sub-folders."""
    dirs = ({"npz": folder / "smplxflame_30", "wav": folder / "wave16k", "TextGrid": folder / "textgrid"}
            if release else {"npz": folder, "wav": folder, "TextGrid": folder})
    for d in dirs.values():
        d.mkdir(parents=True, exist_ok=True)
    np.savez(dirs["npz"] / f"{stem}.npz", **beat2_arrays(frames))
    seconds = frames / FPS + audio_extra
    t = np.arange(int(seconds * 16000)) / 16000
    sf.write(dirs["wav"] / f"{stem}.wav", (0.2 * np.sin(2 * np.pi * 150 * t)).astype(np.float32), 16000,
             subtype="PCM_16")
    if words is not None:
        (dirs["TextGrid"] / f"{stem}.TextGrid").write_text(textgrid(words, seconds))
    return folder
