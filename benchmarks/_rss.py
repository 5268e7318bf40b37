"""Peak resident memory of this process (Linux `/proc`), shared by the benchmarks."""


def peak_rss_mib() -> float:
    """The process high-water mark VmHWM, in MiB (NaN where /proc is not there)."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("VmHWM"):
                    return int(line.split()[1]) / 1024
    except OSError:
        pass
    return float("nan")


def reset_peak_rss() -> None:
    """Reset VmHWM to the current RSS (so the next reading is this stretch's peak)."""
    try:
        with open("/proc/self/clear_refs", "w") as f:
            f.write("5")
    except OSError:
        pass
