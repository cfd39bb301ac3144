"""npz files written atomically and read lazily: a member is read when first asked for, and a
member stored uncompressed is memory-mapped rather than read, so loading a large site's grids
costs little more than reading the zip directory.
"""

from __future__ import annotations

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


def write_npz_atomic(
    path: Path, arrays: Mapping[str, np.ndarray], *, compress: bool = True
) -> None:
    """An npz file (deflated, or stored so that its members can be memory-mapped) written
    through a temporary file in the same folder and ``os.replace``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    buf = io.BytesIO()
    save = np.savez_compressed if compress else np.savez
    save(buf, **arrays)  # type: ignore[arg-type]
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(buf.getbuffer())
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
        self._file: BinaryIO = open(self.path, "rb")  # noqa: SIM115 - closed by close()
        try:
            self._zip = zipfile.ZipFile(self._file)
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
