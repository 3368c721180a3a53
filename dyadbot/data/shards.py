"""Find Seamless participants in plain folders and in webdataset tar shards, one at a time.

Sources are walked in a fixed order (as given; inside folders by sorted name, hidden folders
left out). In a folder, the files `<id>.npz`, `<id>.wav`, `<id>.json` of one directory are one
participant. A tar shard (`.tar`, `.tar.gz`, `.tgz`) is read as a stream, member by member,
with the standard `tarfile` module: members are `<key>.<ext>` (webdataset: the key is the
file id, the extension everything after the first dot); `.mp4` and other members are passed
over without being decoded. A participant is handed on as soon as its three members have been
read, so only one participant's bytes are held at a time (webdataset writes a sample's
members one after the other). Members of other datasets give one skip each; a corrupt member
spoils only its participant; a shard cut short ends with one skip line and the run goes on.
"""

from __future__ import annotations

import os
import tarfile
import zlib
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

from dyadbot import limits
from dyadbot.data.errors import (
    CorruptInput,
    ForeignInput,
    IncompleteInput,
    SkipItem,
    TruncatedShard,
)
from dyadbot.data.pairs import FileId, parse_file_id
from dyadbot.data.seamless_read import PARTS

TAR_SUFFIXES = (".tar", ".tar.gz", ".tgz")


@dataclass(frozen=True)
class FileSet:
    """The parts of one participant: extension → bytes."""

    file_id: FileId
    where: str  # the folder or shard it came from (for messages)
    parts: dict[str, bytes] = field(repr=False)


@dataclass(frozen=True)
class FolderPerson:
    """A participant found in a plain folder (its files are read by the worker)."""

    file_id: FileId
    files: tuple[tuple[str, Path], ...]  # (extension, path)

    def read(self) -> FileSet:
        parts = {}
        for ext, path in self.files:
            try:
                parts[ext] = path.read_bytes()
            except OSError as e:
                raise CorruptInput(f"{path}: cannot be read ({e.strerror or e})") from None
        return FileSet(self.file_id, str(self.files[0][1].parent), parts)


@dataclass(frozen=True)
class Shard:
    """A tar shard to stream."""

    path: Path


@dataclass(frozen=True)
class Skipped:
    """An item of a shard that cannot be used; `file_id` when it is known whose it was."""

    file_id: FileId | None
    error: SkipItem


def is_tar(path: Path) -> bool:
    return path.name.lower().endswith(TAR_SUFFIXES)


def _split(name: str) -> tuple[str, str]:
    """(key, extension) of a member or file name, webdataset style (first dot)."""
    base = name.rsplit("/", 1)[-1]
    key, _, ext = base.partition(".")
    return key, ext.lower()


def _walk(root: Path, skip: Path) -> Iterator[Path]:
    for folder, dirs, files in os.walk(root):
        here = Path(folder)
        dirs[:] = sorted(d for d in dirs if not d.startswith(".") and (here / d).resolve() != skip)
        for name in sorted(files):
            yield here / name


def discover(sources: tuple[Path, ...], out: Path) -> tuple[list[Shard | FolderPerson], list[SkipItem]]:
    """The units of phase 1 (tar shards and folder participants), and files of other datasets."""
    tasks: list[Shard | FolderPerson] = []
    foreign: list[SkipItem] = []
    people: dict[tuple[Path, FileId], list[tuple[str, Path]]] = {}
    skip = out.resolve()
    for src in sources:
        for path in ([src] if src.is_file() else _walk(src, skip)):
            if is_tar(path):
                tasks.append(Shard(path))
                continue
            key, ext = _split(path.name)
            if ext not in PARTS:
                continue
            fid = parse_file_id(key)
            if fid is None:
                foreign.append(ForeignInput(f"{path}: not a Seamless file (its name is not "
                                            "V<v>_S<s>_I<i>_P<p>.npz/.wav/.json)"))
                continue
            people.setdefault((path.parent, fid), []).append((ext, path))
    tasks += [FolderPerson(fid, tuple(sorted(files))) for (_, fid), files in people.items()]
    return tasks, foreign


def stream_shard(path: Path, wanted: Callable[[FileId], bool]) -> Iterator[FileSet | Skipped]:
    """The participants of one tar shard in member order, and a `Skipped` for each bad item.

    `wanted(file_id)` False passes a participant's members over unread (already converted)."""
    where = str(path)
    held: dict[FileId, dict[str, bytes]] = {}
    last = "(start)"
    try:
        with tarfile.open(path, mode="r|*") as tar:
            for member in tar:
                last = member.name
                if not member.isfile():
                    continue
                key, ext = _split(member.name)
                if ext not in PARTS:
                    continue  # .mp4 and anything else: never decoded
                fid = parse_file_id(key)
                if fid is None:
                    yield Skipped(None, ForeignInput(f"{where}: member {member.name} is not a Seamless "
                                                     "participant (its key is not V<v>_S<s>_I<i>_P<p>)"))
                    continue
                if not wanted(fid):
                    continue
                if member.size > limits.cap("MAX_FILE_BYTES"):
                    yield Skipped(fid, CorruptInput(f"{where}: member {member.name} declares {member.size} "
                                                    "bytes, more than a participant file can hold"))
                    continue
                reader = tar.extractfile(member)
                parts = held.setdefault(fid, {})
                parts[ext] = reader.read() if reader is not None else b""
                if all(p in parts for p in PARTS):
                    yield FileSet(fid, where, held.pop(fid))
    except (tarfile.TarError, EOFError, OSError, zlib.error) as e:
        why = f"{type(e).__name__}: {' '.join(str(e).split())[:100]}"
        if last == "(start)":
            yield Skipped(None, CorruptInput(f"{where}: not a readable tar archive ({why})"))
        else:
            yield Skipped(None, TruncatedShard(f"{where}: cut short after member {last} ({why}); "
                                               "the rest of this shard is skipped"))
        return
    for fid, parts in held.items():
        missing = " or ".join(f".{p}" for p in PARTS if p not in parts)
        yield Skipped(fid, IncompleteInput(f"{where}: participant {fid.text} has no {missing} in this shard"))
