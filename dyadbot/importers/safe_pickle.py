"""Read pickles of arrays and torch tensors without ever running code from the file.

A pickle can name any Python callable and have it called while it loads, so an ordinary
`pickle.load` of a downloaded .pkl is a remote-code-execution hole. This unpickler admits an
explicit allow-list of array-rebuilding globals and nothing else: numpy's ndarray/dtype/scalar
reconstruction, `collections.OrderedDict`, latin-1 byte decoding, and torch's tensor and
storage rebuilding. Torch is never imported: its names map to numpy stand-ins in
`torch_tensors`. Three containers are understood:

- a plain pickle (SHOW/TalkSHOW .pkl): numpy arrays, or torch tensors whose storages are
  embedded as `torch.storage._load_from_bytes(<legacy torch.save bytes>)`;
- a torch.save zip archive (`<name>/data.pkl` plus raw `<name>/data/<key>` storages);
- a legacy torch.save stream (magic number, version, system info, main pickle, storage keys,
  then each storage as an int64 element count and raw bytes).
"""

from __future__ import annotations

import codecs
import collections
import functools
import io
import pickle
import struct
import zipfile
from collections.abc import Callable
from pathlib import Path

import numpy as np

from dyadbot import limits
from dyadbot.errors import MotionFormatError
from dyadbot.importers import torch_tensors as tt
from dyadbot.importers.common import require_file

LEGACY_MAGIC = 0x1950A86A20F9469CFC6C  # first object of a legacy torch.save stream
LEGACY_VERSION = 1001


def _latin1_bytes(text: object, encoding: object = "latin1") -> bytes:
    """Stand-in for `_codecs.encode`, which protocol-2 pickles use to carry bytes."""
    if not isinstance(text, str) or codecs.lookup(str(encoding)).name != "iso8859-1":
        raise MotionFormatError("the pickle asks to encode something other than latin-1 text")
    return text.encode("latin1")


def _frombuffer(buf: object, dtype: np.dtype, shape: tuple, order: str) -> np.ndarray:
    """Stand-in for numpy's protocol-5 `_frombuffer` (copies, so the array owns its data)."""
    if not isinstance(dtype, np.dtype) or dtype.hasobject:
        raise MotionFormatError("the pickle holds an array of Python objects, which dyadbot never loads")
    _check_declared(shape, dtype)
    return np.frombuffer(bytes(memoryview(buf)), dtype=dtype).reshape(shape, order=order).copy()


_RECONSTRUCT = np.ndarray.__reduce__(np.empty(0))[0]
_SCALAR = np.float64(0).__reduce__()[0]


def _check_declared(shape: object, dtype: object) -> None:
    """A pickle may ask numpy for any shape; check its size before numpy allocates it."""
    try:
        dims = (shape,) if isinstance(shape, int) else tuple(int(n) for n in shape)  # type: ignore[union-attr]
        itemsize = np.dtype(dtype).itemsize
    except (TypeError, ValueError) as e:
        raise MotionFormatError(f"the pickle asks for an array of invalid shape or type ({e})") from None
    if any(n < 0 for n in dims):
        raise MotionFormatError(f"the pickle asks for an array of negative shape {dims}")
    limits.check_bytes(limits.array_nbytes(dims, itemsize), f"an array of shape {dims}", "",
                       MotionFormatError)


class _Ndarray:
    """Stand-in for `numpy.ndarray` as a pickle names it: calling it checks the size first."""

    def __new__(cls, shape, dtype=float, *args, **kwargs):
        _check_declared(shape, dtype)
        return np.ndarray(shape, dtype, *args, **kwargs)


def _reconstruct(cls: object, shape: object, typecode: object) -> np.ndarray:
    """Stand-in for numpy's `_reconstruct` (the first step of every pickled ndarray)."""
    if cls is not _Ndarray:
        raise MotionFormatError("the pickle rebuilds an array of a class other than numpy.ndarray")
    _check_declared(shape, np.uint8)
    return _RECONSTRUCT(np.ndarray, shape, typecode)


def _scalar(dtype: object, *data: object) -> object:
    """Stand-in for numpy's `scalar`: one value of `dtype`, whose size is checked first."""
    _check_declared((1,), dtype)
    return _SCALAR(dtype, *data)


def _allow_list() -> dict[tuple[str, str], object]:
    allowed: dict[tuple[str, str], object] = {
        ("collections", "OrderedDict"): collections.OrderedDict,
        ("_codecs", "encode"): _latin1_bytes,
        ("numpy", "ndarray"): _Ndarray,
        ("numpy", "dtype"): np.dtype,
        ("torch._utils", "_rebuild_tensor"): tt.rebuild_tensor,
        ("torch._utils", "_rebuild_tensor_v2"): tt.rebuild_tensor_v2,
        ("torch._utils", "_rebuild_tensor_v3"): tt.rebuild_tensor_v3,
        ("torch._utils", "_rebuild_parameter"): tt.rebuild_parameter,
        ("torch._utils", "_rebuild_parameter_with_state"): tt.rebuild_parameter_with_state,
        ("torch._tensor", "_rebuild_from_type_v2"): tt.rebuild_from_type_v2,
        ("torch", "Tensor"): tt.TensorType,
        ("torch._tensor", "Tensor"): tt.TensorType,
        ("torch.nn.parameter", "Parameter"): tt.TensorType,
    }
    for core in ("numpy.core", "numpy._core"):
        allowed[(f"{core}.multiarray", "_reconstruct")] = _reconstruct
        allowed[(f"{core}.multiarray", "scalar")] = _scalar
        allowed[(f"{core}.numeric", "_frombuffer")] = _frombuffer
    for name, kind in tt.STORAGE_TYPES.items():
        for module in ("torch", "torch.cuda", "torch.storage"):
            allowed[(module, name)] = kind
    for name, dtype in tt.DTYPES.items():
        allowed[("torch", name)] = dtype
    return allowed


ALLOWED: dict[tuple[str, str], object] = _allow_list()

Storages = Callable[[tuple], tt.TorchStorage]


class RestrictedUnpickler(pickle.Unpickler):
    """An Unpickler that resolves only `ALLOWED` globals; everything else is refused."""

    def __init__(self, file: io.BufferedIOBase, where: str, storages: Storages | None = None):
        super().__init__(file, encoding="latin1")
        self._where = where
        self._storages = storages

    def find_class(self, module: str, name: str) -> object:
        if (module, name) == ("torch.storage", "_load_from_bytes"):
            return functools.partial(_storage_from_bytes, where=self._where)
        try:
            return ALLOWED[(module, name)]
        except KeyError:
            raise MotionFormatError(
                f"{self._where}: the pickle wants to load {module}.{name}, which dyadbot never runs; "
                "only numpy arrays and torch tensors are read from pickles (re-save the data as .npz)"
            ) from None

    def persistent_load(self, pid: object) -> object:
        if self._storages is None or not isinstance(pid, tuple) or not pid:
            raise MotionFormatError(
                f"{self._where}: the pickle refers to data outside itself; only torch.save files do "
                "that, and this is not one (re-save the data as .npz)"
            )
        if pid[0] != "storage":
            raise MotionFormatError(
                f"{self._where}: the torch file stores {pid[0]!r} objects, not just tensors; re-save "
                "it with plain tensors or as .npz"
            )
        return self._storages(pid)


def load(path: str | Path) -> object:
    """Unpickle the file at `path` (plain pickle or torch.save file), tensors as numpy arrays."""
    p = require_file(path)
    return loads(p.read_bytes(), str(p))


def loads(raw: bytes, where: str = "pickle") -> object:
    """Unpickle `raw`; every failure is a one-line MotionFormatError."""
    try:
        if raw[:4] == b"PK\x03\x04":
            return _load_zip(raw, where)
        return _load_stream(io.BytesIO(raw), where)
    except MotionFormatError as e:
        msg = str(e)
        raise MotionFormatError(msg if msg.startswith(where) else f"{where}: {msg}") from None
    except Exception as e:  # anything the bytes can provoke is a bad file, not a dyadbot bug
        detail = (str(e).splitlines() or [""])[0][:160]
        raise MotionFormatError(
            f"{where}: not a readable pickle ({type(e).__name__}: {detail}); the file may be "
            "truncated or in another format"
        ) from None


def _unpickle(f: io.BytesIO, where: str, storages: Storages | None = None) -> object:
    return RestrictedUnpickler(f, where, storages).load()


def _load_stream(f: io.BytesIO, where: str) -> object:
    first = _unpickle(f, where)
    if type(first) is int and first == LEGACY_MAGIC:
        return _load_legacy(f, where)
    return first


def _storage_from_bytes(blob: object, where: str) -> tt.TorchStorage:
    """Stand-in for torch.storage._load_from_bytes: a storage saved as legacy torch.save bytes."""
    if not isinstance(blob, bytes | bytearray):
        raise MotionFormatError(f"{where}: a pickled torch storage holds no bytes; the file is damaged")
    f = io.BytesIO(bytes(blob))
    magic = _unpickle(f, where)
    if type(magic) is not int or magic != LEGACY_MAGIC:
        raise MotionFormatError(f"{where}: a pickled torch storage is not in torch.save format")
    storage = _load_legacy(f, where)
    if not isinstance(storage, tt.TorchStorage):
        raise MotionFormatError(f"{where}: a pickled torch storage does not hold a storage")
    return storage


def _storage_pid(pid: tuple, where: str) -> tuple[tt.StorageType, str, int, tuple | None]:
    """Split a ('storage', type, key, location, numel[, view]) persistent id."""
    if len(pid) not in (5, 6) or not isinstance(pid[1], tt.StorageType) or not isinstance(pid[4], int):
        raise MotionFormatError(f"{where}: the torch file has a malformed storage reference {pid[:3]!r}")
    view = pid[5] if len(pid) == 6 else None
    return pid[1], str(pid[2]), pid[4], view


def _read_exact(f: io.BytesIO, n: int, where: str) -> bytes:
    buf = f.read(n)
    if n < 0 or len(buf) != n:
        raise MotionFormatError(f"{where}: the torch data ends early; the file is truncated")
    return buf


def _load_legacy(f: io.BytesIO, where: str) -> object:
    """The rest of a legacy torch.save stream, after its magic number."""
    version = _unpickle(f, where)
    if version != LEGACY_VERSION:
        raise MotionFormatError(f"{where}: torch legacy format version {version!r} is not supported")
    info = _unpickle(f, where)
    if isinstance(info, dict) and not info.get("little_endian", True):
        raise MotionFormatError(f"{where}: the torch file was written on a big-endian machine; re-save it")
    start = f.tell()
    # The storages' bytes follow the main pickle, so read it once to learn their types and sizes.
    wanted: dict[str, tuple[tt.StorageType, int]] = {}

    def placeholder(pid: tuple) -> tt.TorchStorage:
        kind, key, numel, _ = _storage_pid(pid, where)
        wanted[key] = (kind, numel)
        return tt.TorchStorage(kind, None)

    _unpickle(f, where, placeholder)
    keys = _unpickle(f, where)
    if not isinstance(keys, list) or set(map(str, keys)) != set(wanted):
        raise MotionFormatError(f"{where}: the torch file's storage list does not match its tensors")
    data: dict[str, tt.TorchStorage] = {}
    for key in map(str, keys):
        kind, numel = wanted[key]
        (count,) = struct.unpack("<q", _read_exact(f, 8, where))
        if count != numel:
            raise MotionFormatError(f"{where}: a torch storage says {count} elements, its tensor {numel}")
        limits.check_bytes(count * kind.dtype.itemsize, f"a torch storage of {count} elements", where,
                           MotionFormatError)
        data[key] = kind.from_bytes(_read_exact(f, count * kind.dtype.itemsize, where))

    def resolve(pid: tuple) -> tt.TorchStorage:
        kind, key, _, view = _storage_pid(pid, where)
        storage = data[key]
        if view is None:
            return storage
        _, offset, size = view
        return tt.TorchStorage(kind, storage.data[offset:offset + size])

    f.seek(start)
    return _unpickle(f, where, resolve)


def _load_zip(raw: bytes, where: str) -> object:
    """A torch.save zip archive: `<prefix>data.pkl` with storages in `<prefix>data/<key>`."""
    with zipfile.ZipFile(io.BytesIO(raw)) as z:
        names = z.namelist()
        limits.check_total_bytes(sum(i.file_size for i in z.infolist()), "the torch archive unpacked",
                                 where, MotionFormatError)
        pkl = [n for n in names if n.endswith("data.pkl") and n.count("/") <= 1]
        if not pkl:
            raise MotionFormatError(
                f"{where}: a zip archive but not a torch.save file; if it is a numpy archive, "
                "name it .npz"
            )
        prefix = pkl[0][: -len("data.pkl")]
        order = "little"
        if f"{prefix}byteorder" in names:
            order = z.read(f"{prefix}byteorder").decode("ascii", "replace").strip()
        cache: dict[str, tt.TorchStorage] = {}

        def resolve(pid: tuple) -> tt.TorchStorage:
            kind, key, numel, _ = _storage_pid(pid, where)
            if key not in cache:
                member = f"{prefix}data/{key}"
                if member not in names:
                    raise MotionFormatError(f"{where}: the torch archive lacks {member}; it is incomplete")
                limits.check_bytes(numel * kind.dtype.itemsize, f"torch storage {member}", where,
                                   MotionFormatError)
                if z.getinfo(member).file_size != numel * kind.dtype.itemsize:
                    raise MotionFormatError(f"{where}: {member} has the wrong size; the archive is damaged")
                cache[key] = kind.from_bytes(z.read(member), order)
            return cache[key]

        return _unpickle(io.BytesIO(z.read(pkl[0])), where, resolve)
