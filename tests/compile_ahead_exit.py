"""The process exits while a `CompileAhead` thread compiles (an interrupted caller):
the thread finishes the program it is compiling, starts no other, and the exit is
clean (no crash inside XLA's compiler at the interpreter's finalisation).

    python tests/compile_ahead_exit.py   # prints "compiled K of 4 before the exit"
"""

import atexit
import functools
import time

import jax

import gaitgeo

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402

from gaitgeo import optimal  # noqa: E402
from gaitgeo.models import SWING_LEG_STATE_0, SWING_LEG_STATE_1, swing_leg  # noqa: E402


def main() -> None:
    leg = swing_leg()
    qa, qb = jnp.asarray(SWING_LEG_STATE_0), jnp.asarray(SWING_LEG_STATE_1)
    makers = [
        functools.partial(optimal.minimum_effort_program, leg, qa, qb, 1.0, nodes=n)
        for n in (9, 10, 11, 12)
    ]
    ahead = gaitgeo.CompileAhead(makers)
    atexit.register(lambda: print(f"compiled {ahead.compiled} of 4 before the exit", flush=True))
    time.sleep(0.5)  # the first program is compiling
    raise KeyboardInterrupt  # what Ctrl-C does


if __name__ == "__main__":
    main()
