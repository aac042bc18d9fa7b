"""Cross-compile a generated law for a Cortex-M target and measure its flash and stack."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
from dataclasses import dataclass

__all__ = ["Target", "TARGETS", "missing_tools", "build_object", "ObjectSize"]


@dataclass(frozen=True)
class Target:
    """A Cortex-M core: its compiler flags and the QEMU board that runs its code.

    Attributes
    ----------
    name : str
        ``"cortex-m0plus"``, ``"cortex-m3"`` or ``"cortex-m4"``.
    cflags : tuple of str
        ``-mcpu``/``-mthumb``/FPU flags (the M4 has its single-precision
        FPU, hard-float ABI; the M0+ and M3 compute float in software).
    board : str
        ``qemu-system-arm -M`` board: ``mps2-an386`` (Cortex-M4),
        ``mps2-an385`` (Cortex-M3), ``microbit`` (nRF51, a Cortex-M0: QEMU
        has no M0+ board; the M0+ build is ARMv6-M code, which the M0 runs
        unchanged).
    clock_hz : float
        The board's clock, for the time of the worst path at one cycle per
        instruction (the MPS2 FPGA images run at 25 MHz, the nRF51 at 16 MHz).
    """

    name: str
    cflags: tuple
    board: str
    clock_hz: float


TARGETS = {
    "cortex-m0plus": Target("cortex-m0plus", ("-mcpu=cortex-m0plus", "-mthumb", "-mfloat-abi=soft"),
                            "microbit", 16e6),
    "cortex-m3": Target("cortex-m3", ("-mcpu=cortex-m3", "-mthumb", "-mfloat-abi=soft"),
                        "mps2-an385", 25e6),
    "cortex-m4": Target("cortex-m4", ("-mcpu=cortex-m4", "-mthumb", "-mfpu=fpv4-sp-d16",
                                      "-mfloat-abi=hard"), "mps2-an386", 25e6),
}

GCC, SIZE, NM, OBJDUMP, QEMU = ("arm-none-eabi-gcc", "arm-none-eabi-size", "arm-none-eabi-nm",
                                "arm-none-eabi-objdump", "qemu-system-arm")
# ISO C99 turns off the contraction of a*b + c into a fused multiply-add, which the M4's
# FPU has and x86-64 without -march does not: the two builds then round alike.
COMMON_FLAGS = ("-std=c99", "-ffp-contract=off", "-ffreestanding", "-ffunction-sections",
                "-fdata-sections", "-Wall", "-Wextra")

APT_PACKAGES = ("gcc-arm-none-eabi", "libnewlib-arm-none-eabi", "qemu-system-arm")


def missing_tools(run=True):
    """Names of the missing programs (``arm-none-eabi-*``, and ``qemu-system-arm`` if ``run``)."""
    needed = [GCC, SIZE, NM, OBJDUMP] + ([QEMU] if run else [])
    return [tool for tool in needed if shutil.which(tool) is None]


def require_tools(run=True):
    missing = missing_tools(run)
    if missing:
        raise RuntimeError(
            f"{', '.join(missing)} not found on PATH. Install the cross toolchain and QEMU, e.g. on "
            f"Debian/Ubuntu: apt-get install -y {' '.join(APT_PACKAGES)}."
        )


def target(name):
    try:
        return TARGETS[name]
    except KeyError:
        raise ValueError(f"target must be one of {sorted(TARGETS)}; got {name!r}.") from None


def _run(cmd, what):
    proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if proc.returncode != 0:
        raise RuntimeError(f"{what} failed (command: {' '.join(cmd)}):\n{proc.stderr.strip()}")
    return proc.stdout


@dataclass(frozen=True)
class ObjectSize:
    """Flash, RAM and stack of a law's object file.

    Attributes
    ----------
    path : str
        The object file (``<function_name>.o``).
    text, data, bss : int
        ``arm-none-eabi-size`` of the object: flash is ``text + data``, static
        RAM ``data + bss``.
    stack : int
        Deepest stack of an entry point from ``-fstack-usage``: the one-state
        function or the batch loop, plus the static evaluator when the
        compiler kept it out of line. Library helpers the code calls (soft
        float, ``__aeabi_lmul``, libm) are not in the object: the stack
        measured in QEMU (:func:`~sktree_symbolic.embedded.run_law`) includes them.
    stack_static : bool
        Whether every counted frame is static (no ``alloca`` / VLA).
    """

    path: str
    text: int
    data: int
    bss: int
    stack: int
    stack_static: bool

    @property
    def flash(self):
        return self.text + self.data

    @property
    def ram(self):
        return self.data + self.bss


def build_object(code, tgt, directory, opt="-Os"):
    """Compile ``code`` (a :class:`~sktree_symbolic.export.CCode`) for ``tgt`` into ``directory``.

    Returns
    -------
    ObjectSize
    """
    require_tools(run=False)
    c_path, _ = code.write(directory)
    obj = os.path.join(directory, f"{code.function_name}.o")
    _run([GCC, *tgt.cflags, *COMMON_FLAGS, opt, "-fstack-usage", "-c", c_path, "-o", obj],
         f"arm-none-eabi-gcc for {tgt.name}")
    out = _run([SIZE, obj], "arm-none-eabi-size").splitlines()
    text, data, bss = (int(v) for v in out[1].split()[:3])
    su_path = os.path.splitext(obj)[0] + ".su"
    frames, static = {}, True
    with open(su_path) as fh:
        for line in fh:
            where, size, kind = line.rstrip("\n").split("\t")
            frames[where.rsplit(":", 1)[-1]] = int(size)
            static &= kind.strip() == "static"
    evaluator = frames.get("sks_law", 0)
    entries = [frames.get(code.function_name, 0), frames.get(code.batch_name, 0)]
    stack = max(entries) + evaluator
    return ObjectSize(obj, text, data, bss, stack, static)


def symbols(elf):
    """``{name: (address, size)}`` of the functions in an ELF file (Thumb bit cleared)."""
    out = _run([NM, "-S", "--defined-only", elf], "arm-none-eabi-nm")
    table = {}
    for line in out.splitlines():
        parts = line.split()
        if len(parts) == 4 and parts[2] in "tTwW":
            table[parts[3]] = (int(parts[0], 16) & ~1, int(parts[1], 16))
    return table


def float_helpers(obj):
    """Library routines the object calls (``__aeabi_*``, libm): what its flash does not count."""
    out = _run([NM, "-u", obj], "arm-none-eabi-nm")
    return sorted({m.group(1) for m in re.finditer(r"U (\S+)", out)})
