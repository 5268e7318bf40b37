"""Files that are either complete or absent: every writer goes through a temporary file
and an atomic rename."""

import csv
import hashlib
import os
import re
import socket
from collections.abc import Callable

import numpy as np


def tmp_suffix() -> str:
    """Suffix of a file being written: host and process, so that processes sharing a
    folder (shards, hosts) never touch each other's writes in flight."""
    return f".tmp-{socket.gethostname()}-{os.getpid()}"


def is_stale_tmp(name: str) -> bool:
    """A temporary file left by a process of this host that is no longer running."""
    m = re.search(r"\.tmp-(.+)-(\d+)", name)
    if m is None or m.group(1) != socket.gethostname():
        return False
    try:
        os.kill(int(m.group(2)), 0)
    except ProcessLookupError:
        return True
    except OSError:
        return False
    return False


def fingerprint(*parts) -> str:
    """A SHA-256 of `parts` (strings, numbers and arrays, by value): what a checkpoint
    records of the job that wrote it, so that a resume of a different job is refused."""
    h = hashlib.sha256()
    for part in parts:
        if isinstance(part, str):
            h.update(part.encode())
        else:
            arr = np.ascontiguousarray(np.asarray(part))
            h.update(f"{arr.dtype}{arr.shape}".encode())
            h.update(arr.tobytes())
    return h.hexdigest()


def atomic_write(path: str, write: Callable[[str], None], suffix: str = "") -> None:
    """Call `write(tmp)` on a temporary path beside `path`, then rename it to `path`.

    `suffix` is appended to the temporary name for writers that insist on an
    extension (`np.savez` adds `.npz` otherwise).
    """
    tmp = f"{path}{tmp_suffix()}{suffix}"
    try:
        write(tmp)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.remove(tmp)
        raise


def atomic_savez(path: str, arrays: dict) -> None:
    """`np.savez(path, **arrays)`, atomically."""
    atomic_write(path, lambda tmp: np.savez(tmp, **arrays), suffix=".npz")


def csv_cell(x) -> str:
    """One CSV cell: a float as its shortest exact decimal (`repr(float)`: numpy 2's
    `repr` of a `np.float64` is `np.float64(…)`), a bool as `true`/`false`."""
    if isinstance(x, (float, np.floating)):
        return repr(float(x))
    if isinstance(x, (bool, np.bool_)):
        return "true" if x else "false"
    return str(x)


def write_csv(path: str, columns: dict[str, np.ndarray]) -> None:
    """Write 1-D columns (header = the dict's keys) to CSV, full-precision floats,
    atomically."""

    def write(tmp):
        names = list(columns)
        with open(tmp, "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(names)
            for row in zip(*(np.asarray(columns[k]).tolist() for k in names)):
                w.writerow([csv_cell(x) for x in row])

    atomic_write(path, write)
