"""Progress on long work: a bar per phase, and where the time went."""

import time
from contextlib import contextmanager

from tqdm.auto import tqdm


class Phases:
    """Named phases of one long job (`gaitgeo paper`), each timed; with `progress`, a
    tqdm bar whose description is the phase running. `summary()` is one line saying
    where the time went."""

    def __init__(self, total: int, *, progress: bool = True, desc: str = ""):
        self.seconds: dict[str, float] = {}
        self._bar = tqdm(total=total, desc=desc, unit="phase", leave=False) if progress else None
        self._start = time.perf_counter()

    @contextmanager
    def phase(self, name: str):
        if self._bar is not None:
            self._bar.set_postfix_str(name)
        t0 = time.perf_counter()
        try:
            yield
        finally:
            self.seconds[name] = self.seconds.get(name, 0.0) + time.perf_counter() - t0
            if self._bar is not None:
                self._bar.update(1)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
            self._bar = None

    def summary(self) -> str:
        total = time.perf_counter() - self._start
        parts = ", ".join(f"{name} {s:.1f} s" for name, s in self.seconds.items())
        return f"Time: {parts} (total {total:.1f} s)."


def bar(total: int, desc: str, progress: bool, unit: str = "solve", initial: int = 0):
    """A tqdm bar, or `None` without `progress` (use it through `note_on`, `advance`
    and `close`, which accept `None`). `initial`: work already done (a resumed job)."""
    if not progress:
        return None
    return tqdm(total=total, initial=initial, desc=desc, unit=unit, leave=False, smoothing=0.1)


def note_on(progress_bar, note: str) -> None:
    """Say what is running now, on the bar (if any)."""
    if progress_bar is not None:
        progress_bar.set_postfix_str(note)


def advance(progress_bar, n: int = 1, **postfix) -> None:
    """Advance the bar (if any) by `n`, showing `postfix` (e.g. failures so far)."""
    if progress_bar is not None:
        progress_bar.update(n)
        if postfix:
            progress_bar.set_postfix(refresh=False, **postfix)


def close(progress_bar) -> None:
    if progress_bar is not None:
        progress_bar.close()
