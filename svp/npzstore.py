"""npz files written atomically and read lazily: a member is read when first asked for, and a
member stored uncompressed is memory-mapped rather than read, so loading a large site's grids
costs little more than reading the zip directory.
"""

from __future__ import annotations

import hashlib
import io
import os
import struct
import tempfile
import threading
import weakref
import zipfile
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import BinaryIO

import numpy as np

#: Bytes of a zip local file header before its name and extra field.
_LOCAL_HEADER = struct.Struct("<4s5H3L2H")
_LOCAL_MAGIC = b"PK\x03\x04"
#: The zip's end record (22 bytes, its last two the comment's length) and the seal this module
#: writes as the zip comment: the SHA-256 of every byte before the end record.
_END_MAGIC = b"PK\x05\x06"
_END_SIZE = 22
_SEAL_PREFIX = b"svp-sha256:"
_SEAL_SIZE = len(_SEAL_PREFIX) + 64


class DamagedFileError(ValueError):
    """A file that is not, byte for byte, the one this module wrote (cut short, overwritten,
    or from elsewhere): its seal is missing or does not match its content."""


def seal(data: bytes) -> bytes:
    """A zip file's bytes with the SHA-256 of its members and directory as its comment."""
    if data[-_END_SIZE : -_END_SIZE + 4] != _END_MAGIC or data[-2:] != b"\0\0":
        raise ValueError("not a zip file without a comment")
    digest = hashlib.sha256(memoryview(data)[:-_END_SIZE]).hexdigest().encode()
    return data[:-2] + struct.pack("<H", _SEAL_SIZE) + _SEAL_PREFIX + digest


def check_seal(data: bytes, *, name: object = "file") -> None:
    """Raise DamagedFileError unless ``data`` is a sealed zip whose content matches its seal."""
    end = len(data) - _SEAL_SIZE - _END_SIZE
    ok = (
        end >= 0
        and data[end : end + 4] == _END_MAGIC
        and data[end + _END_SIZE - 2 : end + _END_SIZE] == struct.pack("<H", _SEAL_SIZE)
        and data[end + _END_SIZE :].startswith(_SEAL_PREFIX)
    )
    if not ok:
        raise DamagedFileError(f"{name} has no seal (cut short, or not written by svp)")
    digest = hashlib.sha256(memoryview(data)[:end]).hexdigest().encode()
    if data[end + _END_SIZE + len(_SEAL_PREFIX) :] != digest:
        raise DamagedFileError(f"{name} does not match its seal (damaged or overwritten)")


def write_npz_atomic(
    path: Path, arrays: Mapping[str, np.ndarray], *, compress: bool = True
) -> None:
    """An npz file (deflated, or stored so that its members can be memory-mapped) written
    through a temporary file in the same folder and ``os.replace``, sealed with the SHA-256
    of its content (:func:`seal`) so a reader can tell it whole."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    buf = io.BytesIO()
    save = np.savez_compressed if compress else np.savez
    save(buf, **arrays)  # type: ignore[arg-type]
    data = seal(buf.getvalue())
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


class LazyNpz(Mapping[str, np.ndarray]):
    """The arrays of an npz file by name (no ``.npy``), each read on first access and kept;
    stored members come back as read-only memory maps. Safe to share between threads.

    So a grid of a large site costs, at load, only the zip directory and its small arrays; each
    landmark's block is read (or mapped) when the planner first asks for that landmark. The
    file stays open from load to close: a cache file replaced meanwhile (``os.replace``) is
    never mixed into a grid being read.
    """

    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        # unbuffered: a read after load goes to the file, never to a stale buffer of it
        self._file: BinaryIO = open(self.path, "rb", buffering=0)  # noqa: SIM115 - closed by close()
        try:
            # the whole file is read and checked against its seal first: one cut short or
            # overwritten is refused here (DamagedFileError), never half used later. Deflated
            # members are then read from that checked copy; stored ones are mapped from the
            # file held open (os.replace gives a rebuilt file a new inode, never this one).
            data = self._file.read()
            check_seal(data, name=self.path)
            self._zip = zipfile.ZipFile(io.BytesIO(data))
            if any(i.compress_type == zipfile.ZIP_STORED for i in self._zip.infolist()):
                self._zip = zipfile.ZipFile(self._file)
            del data
            self._infos = {
                i.filename.removesuffix(".npy"): i
                for i in self._zip.infolist()
                if i.filename.endswith(".npy")
            }
        except BaseException:
            self._file.close()
            raise
        self._cache: dict[str, np.ndarray] = {}
        self._lock = threading.Lock()
        self._finalizer = weakref.finalize(self, _close, self._zip, self._file)

    def close(self) -> None:
        """Close the file; arrays already memory-mapped stay valid."""
        self._finalizer()

    def __enter__(self) -> LazyNpz:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __len__(self) -> int:
        return len(self._infos)

    def __iter__(self) -> Iterator[str]:
        return iter(self._infos)

    def __contains__(self, name: object) -> bool:
        return name in self._infos

    def __getitem__(self, name: str) -> np.ndarray:
        with self._lock:
            arr = self._cache.get(name)
            if arr is None:
                info = self._infos.get(name)
                if info is None:
                    raise KeyError(f"{name} is not in {self.path}")
                if not self._finalizer.alive:
                    raise ValueError(f"{self.path} is closed")
                arr = self._read(info)
                self._cache[name] = arr
        return arr

    @property
    def read(self) -> frozenset[str]:
        """The members read (or mapped) so far."""
        with self._lock:
            return frozenset(self._cache)

    def is_mapped(self, name: str) -> bool:
        """Whether that member is (or will be) memory-mapped rather than read."""
        return self._infos[name].compress_type == zipfile.ZIP_STORED

    def _read(self, info: zipfile.ZipInfo) -> np.ndarray:
        if info.compress_type != zipfile.ZIP_STORED:
            with self._zip.open(info) as f:
                return np.asarray(np.lib.format.read_array(f, allow_pickle=False))
        self._file.seek(info.header_offset)
        head = self._file.read(_LOCAL_HEADER.size)
        fields = _LOCAL_HEADER.unpack(head)
        if fields[0] != _LOCAL_MAGIC:
            raise zipfile.BadZipFile(f"{self.path}: bad local header for {info.filename}")
        name_len, extra_len = fields[-2], fields[-1]
        start = info.header_offset + _LOCAL_HEADER.size + name_len + extra_len
        self._file.seek(start)
        version = np.lib.format.read_magic(self._file)
        if version == (1, 0):
            shape, fortran, dtype = np.lib.format.read_array_header_1_0(self._file)
        elif version == (2, 0):
            shape, fortran, dtype = np.lib.format.read_array_header_2_0(self._file)
        else:
            raise ValueError(f"{self.path}: {info.filename} is .npy version {version}")
        if dtype.hasobject:
            raise ValueError(f"{self.path}: {info.filename} holds Python objects")
        offset = self._file.tell()
        if int(np.prod(shape)) == 0:
            return np.zeros(shape, dtype=dtype)
        return np.memmap(
            self._file,
            dtype=dtype,
            mode="r",
            offset=offset,
            shape=shape,
            order="F" if fortran else "C",
        )


def _close(zf: zipfile.ZipFile, f: BinaryIO) -> None:
    zf.close()
    f.close()
