"""A small disk for the tests of a full one: a tmpfs of a few kilobytes mounted on a folder
(root only; a test that cannot mount one is skipped, saying why)."""

from __future__ import annotations

import contextlib
import subprocess
from collections.abc import Iterator
from pathlib import Path

import pytest


@contextlib.contextmanager
def small_disk(where: Path, *, kib: int) -> Iterator[Path]:
    where.mkdir(parents=True, exist_ok=True)
    mounted = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", f"size={kib}k", "tmpfs", str(where)],
        capture_output=True,
        text=True,
    )
    if mounted.returncode != 0:
        pytest.skip(f"cannot mount a small tmpfs here: {mounted.stderr.strip()}")
    try:
        yield where
    finally:
        subprocess.run(["umount", "-l", str(where)], check=False)


def fill(folder: Path, *, leave_b: int = 0) -> Path:
    """Write a filler file into ``folder`` until the disk has at most ``leave_b`` bytes left."""
    filler = folder / "filler"
    with open(filler, "wb", buffering=0) as f:  # unbuffered: closing it cannot fail
        try:
            while True:
                f.write(b"\0" * 4096)
        except OSError:
            pass
    if leave_b:
        size = filler.stat().st_size
        with open(filler, "r+b") as f:
            f.truncate(max(0, size - leave_b))
    return filler
