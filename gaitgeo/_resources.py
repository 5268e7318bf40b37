"""A long process must not run out of memory mappings.

XLA's CPU runtime compiles every kernel of a program (each fusion, each loop body) as an
object of its own and maps its code, read-only data and writable data separately: three
memory mappings per kernel, about 500 for one shooting solve of the paper's leg, and they
live as long as the compiled program, which JAX's caches keep for the life of the
process. Linux refuses a process more than `vm.max_map_count` mappings (65,530 by
default): a session that has compiled ~130 such programs (a long notebook, a design
study, the test suite in one process) then fails inside XLA's compiler, whose `mmap`
fails, and the process dies (SIGSEGV or SIGABRT in `backend_compile_and_load`) with no
Python error. Native backtrace and reproducer: docs/DESIGN.md, "Dependability".

`MappingGuard` watches the count after each compilation (a `jax.monitoring` listener)
and, when the process nears the limit, frees JAX's compiled-program caches
(`jax.clear_caches()`), with a warning: programs compile again when next called,
instead of the process dying. It is installed when gaitgeo is imported; the fraction
of the limit at which it frees them is 0.6, or `GAITGEO_MAP_FRACTION` (the tests set it
low to see it work).
"""

import os
import time
import warnings

import jax

_COMPILE_EVENT = "/jax/core/compile/backend_compile_duration"
_LIMIT_FILE = "/proc/sys/vm/max_map_count"
_MAPS_FILE = "/proc/self/maps"


class MappingGuard:
    """Frees JAX's caches when this process holds more than `fraction` of the kernel's
    memory-mapping limit. Counting costs a read of `/proc/self/maps` (a few ms at tens
    of thousands of mappings), so it is done at most every `interval` seconds of
    compiling, and on every compilation once the count passes half the threshold."""

    def __init__(self, fraction: float = 0.6, interval: float = 1.0):
        self.fraction = fraction
        self.interval = interval
        self.limit = _read_limit()
        self.freed = 0  # how many times the caches were freed
        self._last_check = -float("inf")
        self._near = False
        self._warned = False

    @property
    def threshold(self) -> int:
        return int(self.fraction * self.limit)

    def __call__(self, event: str, duration: float, **_) -> None:
        if event != _COMPILE_EVENT or self.limit <= 0:
            return
        now = time.monotonic()
        if not self._near and now - self._last_check < self.interval:
            return
        self._last_check = now
        count = mapping_count()
        self._near = count > self.threshold // 2
        if count > self.threshold:
            self.free(count)

    def free(self, count: int) -> None:
        if not self._warned:
            warnings.warn(
                f"gaitgeo: this process holds {count} memory mappings, near the kernel's "
                f"limit vm.max_map_count = {self.limit} (XLA maps every compiled kernel "
                "separately; past the limit the process would crash inside XLA's "
                "compiler). Freeing JAX's compiled-program caches: programs compile "
                "again when next called. To keep them, raise the limit, e.g. `sudo "
                "sysctl vm.max_map_count=1048576`.",
                RuntimeWarning,
                stacklevel=2,
            )
            self._warned = True
        jax.clear_caches()
        self.freed += 1
        # Freeing leaves what the process holds besides compiled programs, which may
        # itself be past half the threshold: recount, so that the next compilations
        # are checked each time rather than once a second.
        self._near = mapping_count() > self.threshold // 2


def mapping_count() -> int:
    """The number of memory mappings of this process (-1 where `/proc` is not there)."""
    try:
        with open(_MAPS_FILE, "rb") as f:
            return f.read().count(b"\n")
    except OSError:
        return -1


def _read_limit() -> int:
    try:
        with open(_LIMIT_FILE) as f:
            return int(f.read())
    except (OSError, ValueError):
        return 0


GUARD = MappingGuard(float(os.environ.get("GAITGEO_MAP_FRACTION", "0.6")))
jax.monitoring.register_event_duration_secs_listener(GUARD)
