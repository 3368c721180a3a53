"""Rebuild torch tensors as numpy arrays, without torch.

Pickled tensors name torch's rebuild functions and storage classes; `safe_pickle` maps those
names to the stand-ins here. A storage is a flat numpy array of its elements; a tensor is a
strided view of it, copied out — after checking the tensor's declared size against
`dyadbot.limits.MAX_ARRAY_BYTES` (a stride-0 tensor of a one-element storage can declare
gigabytes in a few hundred bytes of file).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from dyadbot import limits
from dyadbot.errors import MotionFormatError


@dataclass(frozen=True)
class StorageType:
    """Stand-in for a torch storage class (torch.FloatStorage, …): how its bytes decode."""

    name: str
    dtype: np.dtype  # element type as stored
    bfloat16: bool = False  # stored as the top 16 bits of a float32

    def from_bytes(self, buf: bytes, byteorder: str = "little") -> TorchStorage:
        order = "<" if byteorder == "little" else ">"
        if len(buf) % self.dtype.itemsize:
            raise MotionFormatError(f"torch {self.name} holds {len(buf)} bytes, not a whole number of elements")
        flat = np.frombuffer(buf, dtype=self.dtype.newbyteorder(order)).astype(self.dtype.newbyteorder("="))
        if self.bfloat16:
            flat = (flat.astype(np.uint32) << 16).view(np.float32)
        return TorchStorage(self, flat)


@dataclass(frozen=True)
class TorchStorage:
    """A storage's elements; `data` is None for the placeholders of a first reading pass."""

    kind: StorageType
    data: np.ndarray | None


@dataclass(frozen=True)
class TorchDtype:
    """Stand-in for a torch dtype object (torch.float32, …), as named by `_rebuild_tensor_v3`."""

    name: str
    dtype: np.dtype


class TensorType:
    """Stand-in for torch.Tensor / torch.nn.Parameter as a class named in a pickle."""


_ELEMENTS = {
    "DoubleStorage": "f8", "FloatStorage": "f4", "HalfStorage": "f2", "LongStorage": "i8",
    "IntStorage": "i4", "ShortStorage": "i2", "CharStorage": "i1", "ByteStorage": "u1",
    "BoolStorage": "?", "ComplexFloatStorage": "c8", "ComplexDoubleStorage": "c16",
    "UntypedStorage": "u1",
}  # fmt: skip

STORAGE_TYPES: dict[str, StorageType] = {
    name: StorageType(name, np.dtype(code)) for name, code in _ELEMENTS.items()
}
STORAGE_TYPES["BFloat16Storage"] = StorageType("BFloat16Storage", np.dtype("u2"), bfloat16=True)

DTYPES: dict[str, TorchDtype] = {
    name: TorchDtype(name, np.dtype(code)) for name, code in {
        "float64": "f8", "float32": "f4", "float16": "f2", "int64": "i8", "int32": "i4",
        "int16": "i2", "int8": "i1", "uint8": "u1", "uint16": "u2", "uint32": "u4",
        "uint64": "u8", "bool": "?", "complex64": "c8", "complex128": "c16",
    }.items()
}  # fmt: skip


def _ints(value: object, what: str) -> tuple[int, ...]:
    if not isinstance(value, tuple | list) or not all(isinstance(v, int) and v >= 0 for v in value):
        raise MotionFormatError(f"a pickled tensor has an invalid {what} {value!r}")
    return tuple(value)


def _strided(flat: np.ndarray, offset: object, size: object, stride: object) -> np.ndarray:
    """Copy the tensor `size`/`stride` (in elements) out of `flat` from `offset`."""
    shape, steps = _ints(size, "size"), _ints(stride, "stride")
    if not isinstance(offset, int) or offset < 0 or len(shape) != len(steps):
        raise MotionFormatError("a pickled tensor has an invalid offset or stride")
    limits.check_bytes(limits.array_nbytes(shape, flat.itemsize), f"a pickled tensor of size {shape}",
                       "", MotionFormatError)
    if 0 in shape:
        return np.empty(shape, dtype=flat.dtype)
    last = offset + sum((n - 1) * s for n, s in zip(shape, steps, strict=True))
    if last >= flat.size:
        raise MotionFormatError("a pickled tensor reaches past the end of its storage; the file is damaged")
    view = np.lib.stride_tricks.as_strided(
        flat[offset:], shape=shape, strides=tuple(s * flat.itemsize for s in steps), writeable=False
    )
    return np.array(view)


def _apply_metadata(arr: np.ndarray, metadata: object) -> np.ndarray:
    if isinstance(metadata, dict):
        if metadata.get("conj"):
            arr = np.conj(arr)
        if metadata.get("neg"):
            arr = -arr
    return arr


def _storage(value: object) -> TorchStorage:
    if not isinstance(value, TorchStorage):
        raise MotionFormatError("a pickled tensor does not point at a tensor storage; the file is damaged")
    return value


def rebuild_tensor_v2(storage, storage_offset, size, stride, requires_grad=False,
                      backward_hooks=None, metadata=None) -> np.ndarray:
    """Stand-in for torch._utils._rebuild_tensor_v2 (the usual pickled tensor)."""
    s = _storage(storage)
    if s.data is None:
        return np.empty(0)
    return _apply_metadata(_strided(s.data, storage_offset, size, stride), metadata)


def rebuild_tensor(storage, storage_offset, size, stride) -> np.ndarray:
    """Stand-in for torch._utils._rebuild_tensor (older files)."""
    return rebuild_tensor_v2(storage, storage_offset, size, stride)


def rebuild_tensor_v3(storage, storage_offset, size, stride, requires_grad, backward_hooks,
                      dtype, metadata=None) -> np.ndarray:
    """Stand-in for torch._utils._rebuild_tensor_v3 (untyped storage plus a dtype)."""
    s = _storage(storage)
    if not isinstance(dtype, TorchDtype):
        raise MotionFormatError(f"a pickled tensor has an unsupported element type {dtype!r}")
    if s.data is None:
        return np.empty(0)
    raw = s.data.view(np.uint8)
    if raw.size % dtype.dtype.itemsize:
        raise MotionFormatError("a pickled tensor's storage is not a whole number of elements")
    return _apply_metadata(_strided(raw.view(dtype.dtype), storage_offset, size, stride), metadata)


def rebuild_parameter(data, requires_grad, backward_hooks) -> np.ndarray:
    """Stand-in for torch._utils._rebuild_parameter: a parameter is just its data here."""
    return _array(data)


def rebuild_parameter_with_state(data, requires_grad, backward_hooks, state) -> np.ndarray:
    """Stand-in for torch._utils._rebuild_parameter_with_state (the Python state is dropped)."""
    return _array(data)


REBUILDERS: tuple[Callable[..., np.ndarray], ...] = (
    rebuild_tensor_v2, rebuild_tensor, rebuild_tensor_v3, rebuild_parameter,
    rebuild_parameter_with_state,
)


def rebuild_from_type_v2(func, new_type, args, state) -> np.ndarray:
    """Stand-in for torch._tensor._rebuild_from_type_v2 (tensor with Python attributes)."""
    if func not in REBUILDERS or not isinstance(args, tuple):
        raise MotionFormatError("a pickled tensor names an unexpected rebuild step; the file is damaged")
    return func(*args)


def _array(value: object) -> np.ndarray:
    if not isinstance(value, np.ndarray):
        raise MotionFormatError("a pickled torch parameter holds no tensor; the file is damaged")
    return value
