"""CPU-kernel pinning for the studies (stdlib only: it must run before torch is imported).

torch and MKL pick their kernels by the CPU (AVX2, AVX-512, ...), and a few points of a 3-seed result move
when the weights do. Pinned to AVX2 (measured on an AVX2 machine: the same weights as its default), the studies
compute the same numbers on any x86-64 CPU with AVX2 or more. The variables take effect only before torch is
imported; importing `lerobot_safari` imports nothing, so `safari-quickstart` and `safari-experiment`
(`lerobot_safari.cli.launch`) pin them first. `SAFARI_NATIVE_KERNELS=1` opts out; variables already set are kept.
"""

import os
import platform

PINNED_KERNELS = {"ATEN_CPU_CAPABILITY": "avx2", "MKL_CBWR": "AVX2"}


def cpu_has_avx2() -> bool:
    try:
        with open("/proc/cpuinfo") as f:
            return " avx2" in f.read()
    except OSError:
        return False


def pin_cpu_kernels() -> None:
    if os.environ.get("SAFARI_NATIVE_KERNELS") == "1" or platform.machine().lower() not in (
        "x86_64",
        "amd64",
    ):
        return
    if cpu_has_avx2():
        for key, value in PINNED_KERNELS.items():
            os.environ.setdefault(key, value)
