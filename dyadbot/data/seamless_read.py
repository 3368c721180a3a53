"""One Seamless Interaction participant (`<id>.npz`, `<id>.wav`, `<id>.json`) → a `PersonTrack`.

Motion (npz, 30 Hz, SMPL-H axis-angles):
- `smplh:global_orient` (T,3), `smplh:body_pose` (T,21,3), `smplh:left_hand_pose` and
  `smplh:right_hand_pose` (T,15,3) form the SMPL-H 156-vector (global, body, left, right) and
  go onto the SMPL-X layout with `dyadbot.importers.amass.smplh_to_smplx`
  (`smplx_layout.SMPLH_TO_SMPLX`): SMPL-H has no jaw and no eyes, so those stay at rest (0).
  Hands are absolute (Meta renders them with flat_hand_mean=True), dyadbot's convention.
- The root is in camera coordinates: turned upright like SHOW fits (`world.CAMERA_TO_Y_UP`),
  then turned about the vertical by minus the person's mean heading, so they face +z (their
  camera stands about where the partner sits: inferred, see docs/data.md).
- Hips, knees, ankles and feet are set to rest: the dataset does not capture them (Meta's own
  renderer zeroes them too). Neck and head lose their per-person mean rotation (Meta's fix of
  a neck artifact; `centre_head`), so a person's average gaze is straight ahead (the partner).
- `trans` is zero (`smplh:translation` is a per-camera estimate, not a shared world), betas
  zero (10), and expressions zero (10): `movement:expression` is Imitator's own code, not
  FLAME, so the face stream is marked absent instead of filled with numbers of another space.
- `smplh:is_valid` (and any frame holding NaN) marks invalid frames; `gaps.bridge` fills the
  short ones.

Audio: the mono 48 kHz wav (16-bit or float) is resampled to 16 kHz with
`dyadbot.audio.resample` and padded or cut to the motion's length; a difference over 0.5 s
is an error. Words come from `metadata:transcript` (segments with `words`), voice runs from
`metadata:vad` (`{start, end}` seconds; the words' spans when there is no VAD).
"""

from __future__ import annotations

import io
import json
import math

import numpy as np
from scipy.spatial.transform import Rotation

from dyadbot import limits
from dyadbot import smplx_layout as L
from dyadbot.audio import Word, resample
from dyadbot.corpus.dataset import MAX_MISMATCH
from dyadbot.data import gaps
from dyadbot.data.errors import CorruptInput, ForeignInput, IncompleteInput, MismatchedInput
from dyadbot.data.npz_members import array_names, read_arrays
from dyadbot.data.person import PersonTrack, fit_length, samples_for, to_pcm16
from dyadbot.data.speaking import word_spans
from dyadbot.data.spec import FPS, SR
from dyadbot.importers import world
from dyadbot.importers.amass import smplh_to_smplx

PARTS = ("npz", "wav", "json")
BODY = ("smplh:global_orient", "smplh:body_pose", "smplh:left_hand_pose", "smplh:right_hand_pose")
VALID = "smplh:is_valid"
_WIDTH = {"smplh:global_orient": 3, "smplh:body_pose": 63, "smplh:left_hand_pose": 45,
          "smplh:right_hand_pose": 45}
_LOWER = L.pose_columns(L.LOWER_BODY)
_ROOT = L.pose_columns(L.GLOBAL)
_HEAD = (L.joint_index("neck"), L.joint_index("head"))


def _smplh_poses(arrays: dict[str, np.ndarray], where: str) -> np.ndarray:
    """(T, 156) SMPL-H poses from the four pose arrays (any of (T, n, 3) or (T, 3n))."""
    cols = []
    for key in BODY:
        a = arrays[key]
        if a.dtype.kind not in "iuf" or a.ndim < 2:
            raise CorruptInput(f"{where}: '{key}' has shape {a.shape} ({a.dtype}); expected (T, {_WIDTH[key]})")
        a = a.reshape(a.shape[0], -1)
        if a.shape[1] != _WIDTH[key]:
            raise CorruptInput(f"{where}: '{key}' has {a.shape[1]} values per frame; expected {_WIDTH[key]}")
        cols.append(a.astype(np.float64))
    lengths = {c.shape[0] for c in cols} | {arrays[VALID].reshape(-1).shape[0]}
    if len(lengths) != 1:
        raise CorruptInput(f"{where}: the smplh arrays have different frame counts {sorted(lengths)}")
    return np.concatenate(cols, axis=1)


def _face_forward(poses: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """Turn the roots about the vertical so that the mean heading (valid frames) is +z."""
    fwd = Rotation.from_rotvec(poses[valid][:, _ROOT]).apply(L.FORWARD)
    heading = math.atan2(float(np.sum(fwd[:, 0])), float(np.sum(fwd[:, 2])))
    turned, _ = world.reorient(poses, np.zeros((poses.shape[0], 3)),
                               Rotation.from_rotvec(-heading * L.UP))
    return turned


def _centre_head(poses: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """Neck and head without their mean rotation over the valid frames (composed as rotations)."""
    out = poses.copy()
    for j in _HEAD:
        cols = L.pose_columns((j,))
        rots = Rotation.from_rotvec(poses[:, cols])
        out[:, cols] = (Rotation.from_rotvec(poses[valid][:, cols]).mean().inv() * rots).as_rotvec()
    return out


def motion(npz: bytes, where: str, centre_head: bool, max_gap: int) -> tuple[np.ndarray, np.ndarray, dict]:
    """(poses (T,165), valid (T,), figures) of one participant's npz."""
    names = array_names(npz, where)
    if not any(n.startswith("smplh:") for n in names):
        shown = ", ".join(sorted(names)[:6]) or "none"
        raise ForeignInput(f"{where}: not a Seamless participant .npz (no smplh:* arrays; it holds "
                           f"{shown}); is it a file of another dataset?")
    missing = [k for k in (*BODY, VALID) if k not in names]
    if missing:
        raise IncompleteInput(f"{where}: the .npz lacks {', '.join(missing)}")
    arrays = read_arrays(npz, (*BODY, VALID), where)
    raw = _smplh_poses(arrays, where)
    T = raw.shape[0]
    if T < 2:
        raise CorruptInput(f"{where}: {T} frame(s) of motion; at least 2 are needed")
    limits.check_length(T, FPS, where, CorruptInput)
    valid = arrays[VALID].reshape(-1).astype(bool) & np.isfinite(raw).all(axis=1)
    if not valid.any():
        raise CorruptInput(f"{where}: no valid frame (smplh:is_valid is false everywhere)")
    given_invalid = int(T - valid.sum())
    raw[~valid] = 0.0
    poses = smplh_to_smplx(raw)
    poses[:, _LOWER] = 0.0
    poses, _ = world.reorient(poses, np.zeros((T, 3)), world.CAMERA_TO_Y_UP)
    poses = _face_forward(poses, valid)
    if centre_head:
        poses = _centre_head(poses, valid)
    poses, valid, bridged = gaps.bridge(poses, valid, max_gap)
    poses[~valid] = 0.0
    return poses, valid, {"frames": T, "invalid_frames": given_invalid, "bridged_frames": bridged}


def audio(wav: bytes, frames: int, where: str) -> np.ndarray:
    """The participant's audio at 16 kHz as int16, cut or padded to `frames` of motion."""
    import soundfile as sf

    try:
        data, rate = sf.read(io.BytesIO(wav), dtype="float32", always_2d=True)
    except (RuntimeError, ValueError, TypeError, OSError, EOFError) as e:  # libsndfile errors are RuntimeErrors
        raise CorruptInput(f"{where}: the .wav cannot be decoded ({' '.join(str(e).split())[:120]})") from None
    if data.shape[0] == 0:
        raise CorruptInput(f"{where}: the .wav holds no samples")
    if data.shape[1] != 1:
        raise CorruptInput(f"{where}: the .wav has {data.shape[1]} channels; Seamless files are mono, "
                           "one file per participant")
    limits.check_sample_rate(rate, where, CorruptInput)
    if not np.isfinite(data).all():
        raise CorruptInput(f"{where}: the .wav holds NaN or infinite samples")
    seconds, want = data.shape[0] / rate, frames / FPS
    if abs(seconds - want) > MAX_MISMATCH:
        raise MismatchedInput(f"{where}: audio {seconds:.2f} s and motion {want:.2f} s (at 30 Hz) differ "
                              f"by more than {MAX_MISMATCH:g} s")
    return to_pcm16(fit_length(resample(data[:, 0], int(rate), SR), samples_for(frames)))


def _seconds(value: object) -> float | None:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value) or value < 0:
        return None
    return float(value)


def _words(segments: object, where: str) -> tuple[tuple[Word, ...], int]:
    """Timed words of `metadata:transcript`, and how many words had no usable times."""
    if segments is None:
        return (), 0
    if not isinstance(segments, list):
        raise CorruptInput(f"{where}: 'metadata:transcript' is not a list of segments")
    words, untimed = [], 0
    for seg in segments:
        for w in (seg.get("words") or []) if isinstance(seg, dict) else []:
            if not isinstance(w, dict):
                untimed += 1
                continue
            text, a, b = " ".join(str(w.get("word", "")).split()), _seconds(w.get("start")), _seconds(w.get("end"))
            if not text or a is None or b is None or b <= a:
                untimed += 1
                continue
            words.append(Word(text, a, b))
    return tuple(sorted(words, key=lambda w: (w.start, w.end))), untimed


def _vad(items: object, where: str) -> np.ndarray | None:
    if items is None:
        return None
    if not isinstance(items, list):
        raise CorruptInput(f"{where}: 'metadata:vad' is not a list of {{start, end}} segments")
    spans = [(_seconds(it.get("start")), _seconds(it.get("end"))) for it in items if isinstance(it, dict)]
    return np.array([(a, b) for a, b in spans if a is not None and b is not None and b > a],
                    np.float64).reshape(-1, 2)


def metadata(raw: bytes, where: str) -> tuple[tuple[Word, ...], np.ndarray, dict]:
    """(words, voice runs, figures) from the participant's JSON."""
    try:
        data = json.loads(raw.decode("utf-8-sig"))
    except (UnicodeDecodeError, json.JSONDecodeError) as e:
        raise CorruptInput(f"{where}: the .json is not readable JSON ({type(e).__name__})") from None
    if not isinstance(data, dict):
        raise CorruptInput(f"{where}: the .json is not an object with metadata:* keys")
    if "metadata:vad" not in data and "metadata:transcript" not in data:
        raise ForeignInput(f"{where}: the .json has neither metadata:vad nor metadata:transcript; "
                           "is it a file of another dataset?")
    words, untimed = _words(data.get("metadata:transcript"), where)
    vad = _vad(data.get("metadata:vad"), where)
    voice = vad if vad is not None else word_spans(words)
    return words, voice, {"words": len(words), "untimed_words": untimed, "no_vad": int(vad is None)}


def read_participant(name: str, parts: dict[str, bytes], where: str, centre_head: bool,
                     max_gap: int) -> PersonTrack:
    """Convert one participant; a SkipItem error says why it cannot be."""
    missing = [f".{p}" for p in PARTS if p not in parts]
    if missing:
        raise IncompleteInput(f"{where}: participant {name} has no {' or '.join(missing)}")
    poses, valid, figures = motion(parts["npz"], f"{where}: {name}.npz", centre_head, max_gap)
    words, voice, more = metadata(parts["json"], f"{where}: {name}.json")
    pcm = audio(parts["wav"], poses.shape[0], f"{where}: {name}.wav")
    T = poses.shape[0]
    return PersonTrack(name, poses, np.zeros((T, 10)), np.zeros(10), valid, pcm, words, voice,
                       {**figures, **more})
