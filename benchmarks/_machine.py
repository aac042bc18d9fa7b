"""What every benchmark records about the machine it ran on."""

import datetime
import os
import platform


def cpu_model():
    """The processor's model name (``/proc/cpuinfo``), or platform's guess."""
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def machine_info(**extra):
    """CPU, core count, Python, load average and date, plus ``extra`` fields.

    The load average is part of the record because two CPU-bound processes on
    two cores halve each other's speed.
    """
    try:
        load = os.getloadavg()
    except OSError:
        load = None
    return {
        "cpu": cpu_model(),
        "cores": os.cpu_count(),
        "python": platform.python_version(),
        "platform": platform.platform(),
        "load_average": load,
        "date": datetime.date.today().isoformat(),
        **extra,
    }
