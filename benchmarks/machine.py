"""The machine a benchmark ran on, in one line (for the figures recorded in docs/)."""

from __future__ import annotations

import os
import platform


def describe() -> str:
    """Cores, architecture, CPU model, kernel and Python version."""
    model = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as f:
            for line in f:
                if line.startswith("model name"):
                    model = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return (f"{os.cpu_count()} cores {platform.machine()} ({model}), Linux {platform.release()}, "
            f"Python {platform.python_version()}")
