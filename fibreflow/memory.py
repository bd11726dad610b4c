"""Peak resident memory of this process, in MB. Linux's VmHWM is the peak of this program's own
image (reset when a process execs another program; ru_maxrss is not, and counts the parent's image
a child was forked from)."""
from __future__ import annotations

PEAK_FILE = "peak_mb.{rank}"  # a LAMMPS worker rank's peak, in its run directory, read by the runner


def peak_rss_mb() -> float:
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) / 1024.0  # kB
    except OSError:
        pass
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
