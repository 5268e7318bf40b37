"""The `gaitgeo` command line: `main` (`main.py`) owns the process and dispatches to
`demo` and `paper` (`paper.py`), `plan` (`plan.py`), `sweep` (`sweep.py`) and `design`
(`design.py`); `common.py` holds what they share."""

from .main import main as main
