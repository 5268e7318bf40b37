"""matplotlib for the package's figures, imported only when plotting (an optional
dependency: `gaitgeo[plot]`), with the non-interactive Agg backend."""


def pyplot():
    """`matplotlib.pyplot` with the Agg backend, or a clear `ImportError`."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError as e:  # pragma: no cover - depends on the environment
        raise ImportError(
            "Plotting needs matplotlib: pip install 'gaitgeo[plot]' (or matplotlib)."
        ) from e
    return plt


def save(fig, path: str) -> None:
    """Lay out, write at 120 dpi and close a figure."""
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    pyplot().close(fig)
