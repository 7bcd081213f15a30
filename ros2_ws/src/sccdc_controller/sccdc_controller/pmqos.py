"""The kernel's PM QoS request for the CPUs' wake-up latency, as cyclictest makes it.

While a process holds ``/dev/cpu_dma_latency`` open with a value written to it, no CPU of
the machine enters an idle state that takes longer than that to leave; 0 keeps an idle CPU
polling instead of halting. On the project's VM the first work after a halt ran 10-20x
slower than back to back (``bench/wake_probe.py``; a halted vCPU hands its core to the host,
and cold caches are the likely cause). No ROS here: the nodes and the bench's probes share it.
"""

from __future__ import annotations

import os
import struct

from .core.errors import ConfigError

#: the kernel's PM QoS device (Linux, Documentation/power/pm_qos_interface.rst)
PM_QOS_DEVICE = "/dev/cpu_dma_latency"
#: the open request: the kernel keeps it for as long as the file stays open
_held_fds: list[int] = []


def hold_cpu_latency(limit_us: int, what: str) -> None:
    """Hold a request that no CPU idles in a state slower than ``limit_us`` to leave.

    It lasts until :func:`release_cpu_latency` or the end of the process; a second call
    replaces it. It is the machine's, not the process's. Raises ConfigError naming
    ``what`` (the parameter or option that asked) where the device is absent or not
    writable.
    """
    head = f"{what} = {limit_us}"
    try:
        fd = os.open(PM_QOS_DEVICE, os.O_WRONLY | os.O_CLOEXEC)
    except FileNotFoundError:
        raise ConfigError(f"{head}: {PM_QOS_DEVICE} does not exist here (no PM QoS); set -1") from None
    except PermissionError:
        raise ConfigError(f"{head}: writing {PM_QOS_DEVICE} is not permitted for this user (it needs root, or a "
                          "udev rule giving a group write access); set -1 to leave the CPUs' idle states alone"
                          ) from None
    except OSError as exc:  # a read-only mount, a device that refuses to open
        raise ConfigError(f"{head}: {PM_QOS_DEVICE} cannot be opened for writing ({exc.strerror}); set -1") from None
    try:
        os.write(fd, struct.pack("=i", limit_us))
    except OSError as exc:
        os.close(fd)
        raise ConfigError(f"{head}: {PM_QOS_DEVICE} refused the request ({exc.strerror}); set -1") from None
    release_cpu_latency()
    _held_fds.append(fd)


def release_cpu_latency() -> None:
    """Drop the request :func:`hold_cpu_latency` holds, if any."""
    while _held_fds:
        os.close(_held_fds.pop())
