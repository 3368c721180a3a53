"""Builders of bad input files for the bad-input tests; every file is made at test time.

Bombs declare far more than they hold (an npy header, a zip directory entry, a pickled
tensor's size), so they are tiny on disk. Pickles are written opcode by opcode: no torch.
"""

from __future__ import annotations

import io
import pickle
import shutil
import struct
import zipfile
from pathlib import Path

import numpy as np
import soundfile as sf

from dyadbot.importers.safe_pickle import LEGACY_MAGIC, LEGACY_VERSION
from dyadbot.npz import write_npz
from dyadbot.robot import SHIPPED_DIR, load_robot

HUGE = 10**10  # elements: 40-80 GB as float32/float64


# --- motion and trajectory files ------------------------------------------------------------

def beat2_arrays(T: int = 60, fps: float = 30.0) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(0)
    return {"poses": rng.normal(0, 0.05, (T, 165)), "expressions": np.zeros((T, 100)),
            "trans": np.zeros((T, 3)), "betas": np.zeros(300), "mocap_frame_rate": np.float64(fps)}


def save_arrays(path: Path, arrays: dict[str, np.ndarray]) -> Path:
    np.savez(path, **arrays)
    return path


def trajectory_arrays(robot_name: str = "desk-dxl", fps: float = 50.0, n: int = 50,
                      robots_entry: str | None = None, t=None) -> dict[str, np.ndarray]:
    """The arrays of a trajectory file, written without the Trajectory class (so any value fits)."""
    robot = load_robot(robot_name)
    arrays = {"fps": np.float64(fps), "robots": np.array([robots_entry or robot_name]),
              "joints_0": np.array(robot.joint_names),
              "positions_0": np.zeros((n, len(robot.joints))), "source": np.array("bad-input test")}
    if t is not None:
        arrays["t"] = np.asarray(t, dtype=float)
    return arrays


def write_trajectory(path: Path, **kw) -> Path:
    write_npz(path, trajectory_arrays(**kw))
    return path


def npy_header_bytes(shape: tuple, descr: str = "<f8", data: bytes = b"") -> bytes:
    """An .npy whose header declares `shape` but which carries only `data`."""
    buf = io.BytesIO()
    np.lib.format.write_array_header_1_0(buf, {"descr": descr, "fortran_order": False, "shape": shape})
    return buf.getvalue() + data


def npy_bytes(arr: np.ndarray) -> bytes:
    buf = io.BytesIO()
    np.lib.format.write_array(buf, np.asanyarray(arr), allow_pickle=True)
    return buf.getvalue()


def zip_members(path: Path, members: dict[str, bytes]) -> Path:
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as zf:
        for name, data in members.items():
            zf.writestr(name, data)
    return path


def declare_size(path: Path, member: str, size: int) -> Path:
    """Rewrite the zip directory so that `member` claims `size` unpacked bytes (a bomb's header)."""
    raw = bytearray(path.read_bytes())
    name = member.encode()
    at = 0
    while (at := raw.find(b"PK\x01\x02", at)) >= 0:
        n = struct.unpack_from("<H", raw, at + 28)[0]
        if raw[at + 46: at + 46 + n] == name:
            struct.pack_into("<I", raw, at + 24, size)
        at += 4
    path.write_bytes(bytes(raw))
    return path


def beat2_with_members(path: Path, extra: dict[str, bytes], arrays=None) -> Path:
    members = {f"{k}.npy": npy_bytes(v) for k, v in (arrays or beat2_arrays()).items()}
    members.update(extra)
    return zip_members(path, members)


# --- pickles --------------------------------------------------------------------------------

def _text(s: str) -> bytes:
    b = s.encode()
    return b"X" + struct.pack("<I", len(b)) + b


def _int(n: int) -> bytes:
    if -(2**31) <= n < 2**31:
        return b"J" + struct.pack("<i", n)
    body = n.to_bytes((n.bit_length() + 8) // 8, "little", signed=True)
    return b"\x8a" + bytes([len(body)]) + body


def _global(module: str, name: str) -> bytes:
    return b"c" + module.encode() + b"\n" + name.encode() + b"\n"


def _tuple(*items: bytes) -> bytes:
    return b"(" + b"".join(items) + b"t"


def _storage_pid(numel: int) -> bytes:
    return _tuple(_text("storage"), _global("torch", "FloatStorage"), _text("0"), _text("cpu"), _int(numel)) + b"Q"


def _rebuild(storage: bytes, size: int, stride: int) -> bytes:
    return (_global("torch._utils", "_rebuild_tensor_v2")
            + _tuple(storage, _int(0), _tuple(_int(size)), _tuple(_int(stride)), b"\x89",
                     _global("collections", "OrderedDict") + b")R") + b"R")


def stride0_tensor_pickle(size: int = HUGE) -> bytes:
    """A plain pickle of a torch tensor of `size` floats viewing a 1-element storage (stride 0),
    the storage embedded as legacy torch.save bytes — a few hundred bytes in all."""
    blob = (pickle.dumps(LEGACY_MAGIC, 2) + pickle.dumps(LEGACY_VERSION, 2)
            + pickle.dumps({"protocol_version": LEGACY_VERSION, "little_endian": True}, 2)
            + b"\x80\x02" + _storage_pid(1) + b"." + pickle.dumps(["0"], 2)
            + struct.pack("<q", 1) + struct.pack("<f", 1.0))
    storage = _global("torch.storage", "_load_from_bytes") + _tuple(b"B" + struct.pack("<I", len(blob)) + blob) + b"R"
    return b"\x80\x02" + _rebuild(storage, size, 0) + b"."


def ndarray_call_pickle(rows: int = HUGE) -> bytes:
    """A SHOW-like clip whose poses are `numpy.ndarray((rows, 3))`, called by the pickle."""
    return clip_pickle_with(_global("numpy", "ndarray") + _tuple(_tuple(_int(rows), _int(3)), _text("f8")) + b"R")


def clip_pickle_with(value: bytes) -> bytes:
    """A dict pickle {global_orient: value, body_pose_axis: value}."""
    return b"\x80\x02}(" + _text("global_orient") + value + _text("body_pose_axis") + value + b"u."


def torch_zip_huge_storage(path: Path, numel: int = HUGE) -> Path:
    """A torch.save zip archive whose tensor names a storage of `numel` floats (4 bytes stored)."""
    data = b"\x80\x02" + _rebuild(_storage_pid(numel), numel, 1) + b"."
    return zip_members(path, {"archive/data.pkl": data, "archive/data/0": b"\0\0\0\0"})


# --- audio ----------------------------------------------------------------------------------

def wav(path: Path, seconds: float = 1.0, sr: int = 16000, noise: bool = False) -> Path:
    rng = np.random.default_rng(1)
    n = int(seconds * sr)
    y = rng.uniform(-0.5, 0.5, n) if noise else 0.3 * np.sin(2 * np.pi * 220 * np.arange(n) / sr)
    sf.write(path, y.astype(np.float32), sr, subtype="PCM_16")
    return path


def truncate(path: Path, keep: float = 0.5) -> Path:
    raw = path.read_bytes()
    path.write_bytes(raw[: int(len(raw) * keep)])
    return path


def wav_with_rate(path: Path, rate: int) -> Path:
    """A valid PCM WAV whose header says `rate` samples per second."""
    wav(path, 0.5)
    raw = bytearray(path.read_bytes())
    fmt = raw.find(b"fmt ")
    struct.pack_into("<I", raw, fmt + 12, rate)
    struct.pack_into("<I", raw, fmt + 16, rate * 2)
    path.write_bytes(bytes(raw))
    return path


# --- robots ---------------------------------------------------------------------------------

def robot_copy(folder: Path, edit=lambda s: s, edit_mjcf=lambda s: s, source: str = "desk-dxl",
               name: str | None = None) -> Path:
    """A copy of a shipped robot in `folder/<name>/` with robot.toml and MJCF text edited."""
    name = name or source
    dst = folder / name
    if dst.exists():
        shutil.rmtree(dst)
    shutil.copytree(SHIPPED_DIR / source, dst)
    toml = dst / "robot.toml"
    text = toml.read_text().replace(f'name = "{source}"', f'name = "{name}"')
    toml.write_text(edit(text))
    mjcf = dst / f"{source}.xml"
    mjcf.write_text(edit_mjcf(mjcf.read_text()))
    return toml


# --- size and rate bombs -------------------------------------------------------------------

BOMBS = {  # name → (loader, text the refusal contains), in the order `bombs` makes them
    "npy header in an npz declares 13 TB": ("motion", "declares"),
    "zip member declares 4 GB": ("motion", "declares"),
    "BEAT2 with an extra 4e9-byte member": ("motion", "declares"),
    "npy header declares 21 TB": ("motion", "declares"),
    "stride-0 torch tensor of 1e10 floats": ("motion", "declares"),
    "pickle calls numpy.ndarray((1e10, 3))": ("motion", "declares"),
    "torch zip storage of 1e10 floats": ("motion", "declares"),
    "motion at 0.001 fps": ("motion", "outside 1..1000 fps"),
    "motion at 1e9 fps": ("motion", "outside 1..1000 fps"),
    "trajectory at 0.001 Hz": ("trajectory", "outside 1..1000 fps"),
    "trajectory at 1e9 Hz": ("trajectory", "outside 1..1000 fps"),
    "trajectory times spanning 1e9 s": ("trajectory", "more than the cap"),
    "WAV at 1 Hz": ("audio", "sample rate 1 Hz"),
}


def bombs(d: Path) -> dict[str, tuple[Path, str, str]]:
    """name → (file, loader: 'motion' | 'trajectory' | 'audio', text the refusal contains)."""
    arrays = beat2_arrays()
    npy_zip = zip_members(d / "npy_header_bomb.npz", {
        **{f"{k}.npy": npy_bytes(v) for k, v in arrays.items() if k != "poses"},
        "poses.npy": npy_header_bytes((HUGE, 165))})
    member = declare_size(beat2_with_members(d / "member_bomb.npz", {}), "poses.npy", 0xFFFFFFF0)
    extra = declare_size(beat2_with_members(d / "beat2_extra_member.npz", {"extra.npy": npy_bytes(np.zeros(4))}),
                           "extra.npy", 4_000_000_000)
    npy = d / "npy_bomb.npy"
    npy.write_bytes(npy_header_bytes((HUGE, 265), data=b"\0" * 64))
    stride0 = d / "stride0_tensor.pkl"
    stride0.write_bytes(stride0_tensor_pickle())
    ndarray = d / "ndarray_call.pkl"
    ndarray.write_bytes(ndarray_call_pickle())
    torch_zip = torch_zip_huge_storage(d / "torch_storage.pt")
    slow = save_arrays(d / "slow_motion.npz", beat2_arrays(fps=0.001))
    fast = save_arrays(d / "fast_motion.npz", beat2_arrays(fps=1e9))
    slow_traj = write_trajectory(d / "slow_traj.npz", fps=0.001)
    fast_traj = write_trajectory(d / "fast_traj.npz", fps=1e9)
    long_t = write_trajectory(d / "long_times.npz", n=2, t=[0.0, 1e9])
    low_rate = wav_with_rate(d / "one_hertz.wav", 1)
    files = [npy_zip, member, extra, npy, stride0, ndarray, torch_zip, slow, fast, slow_traj, fast_traj,
             long_t, low_rate]
    return {name: (path, *BOMBS[name]) for name, path in zip(BOMBS, files, strict=True)}


# robot.toml / MJCF edits of desk-dxl → text of the one-line refusal
TOML_CASES = {
    "limits beyond the encoder range": (lambda s: s.replace("lower = -1.0\nupper = 1.0", "lower = -3.5\nupper = 3.5", 1),
                                        "outside the encoder range"),
    "max_velocity above the no-load speed": (lambda s: s.replace("max_velocity = 2.5", "max_velocity = 1000"),
                                             "below the servo's no-load speed"),
    "negative soft_margin": (lambda s: s.replace("soft_margin = 0.05", "soft_margin = -0.1"), "soft_margin must be >= 0"),
    "no_load_speed above the data sheet": (lambda s: s.replace("no_load_speed = 5.97", "no_load_speed = 60"),
                                           "data sheet"),
    "max_acceleration beyond the servo": (lambda s: s.replace("max_acceleration = 30.0", "max_acceleration = 50000"),
                                          "more than the servo can give"),
    "max_acceleration below one register step": (lambda s: s.replace("max_acceleration = 30.0", "max_acceleration = 0.01"),
                                                 "one step of the"),
    "zero_ticks outside the encoder": (lambda s: s.replace("max_acceleration = 30.0", "max_acceleration = 30.0\nzero_ticks = 5000", 1),
                                       "zero_ticks 5000"),
    "unsupported baud rate": (lambda s: s.replace("baudrate = 1000000", "baudrate = 1234"), "baudrate 1234"),
    "wrong ticks per turn": (lambda s: s.replace("ticks_per_rev = 4096", "ticks_per_rev = 1000"), "ticks_per_rev"),
    "name that is a path": (lambda s: s.replace('name = "desk-dxl"', 'name = "../desk-dxl"'), "not a robot name"),
    "mjcf climbing out": (lambda s: s.replace('mjcf = "desk-dxl.xml"', 'mjcf = "../../desk-dxl/desk-dxl.xml"'),
                          "leads out of the robot's folder"),
    "mjcf absolute": (lambda s: s.replace('mjcf = "desk-dxl.xml"', 'mjcf = "/etc/hostname"'), "is absolute"),
    "mjcf not xml": (lambda s: s.replace('mjcf = "desk-dxl.xml"', 'mjcf = "robot.toml"'), "ends in .xml"),
}

MJCF_CASES = {
    "invalid XML": (lambda s: s.replace("</mujoco>", "</mujoc"), "not valid XML"),
    "joint missing": (lambda s: s.replace('<joint name="jaw"', '<joint name="jaw2"'), "missing from the MJCF: jaw"),
    "schema error": (lambda s: s.replace('<joint name="jaw"', '<joint name="jaw" springyness="3"'), "invalid MJCF"),
    "include outside": (lambda s: s.replace("<worldbody>", '<include file="../../../../etc/passwd"/><worldbody>', 1),
                        "outside the robot's folder"),
    "mesh outside": (lambda s: s.replace("<worldbody>", '<asset><mesh name="m" file="/etc/passwd"/></asset><worldbody>', 1),
                     "outside the robot's folder"),
    "actuators declared": (lambda s: s.replace("</mujoco>", '<actuator><motor joint="jaw"/></actuator></mujoco>'),
                           "declares actuators"),
    "slide joint": (lambda s: s.replace('<joint name="jaw" type="hinge"', '<joint name="jaw" type="slide"'),
                    "must be hinges"),
}
