"""Run a cross-compiled law under ``qemu-system-arm`` with semihosting, and count its instructions.

The harness is a vector table and reset handler (copy ``.data``, zero
``.bss``, enable the FPU on an M4), one linker script that fits every board
used here (256 kB of flash at 0, 16 kB of RAM at ``0x20000000``: the
nRF51's, inside the MPS2's), and a ``main`` that calls the one-state
function on every state, writes each output's bits in hex through the
semihosting call ``SYS_WRITE0``, checks the batch entry point against the
one-state calls, measures the deepest stack by painting the free RAM first,
and leaves through ``SYS_EXIT``. QEMU runs it with ``-singlestep -d
exec,nochain``, which logs every executed instruction's address; the
instructions from the law's entry to the return into ``main`` are one
call's.
"""

from __future__ import annotations

import os
import subprocess

import numpy as np

from ._build import COMMON_FLAGS, GCC, QEMU, _run, require_tools, symbols

__all__ = ["run_law", "QemuRun"]

_STARTUP = r"""
#include <stdint.h>
extern uint32_t _sidata, _sdata, _edata, _sbss, _ebss, _estack;
int main(void);
static int sks_semihost(int op, const void *arg)
{
    register int r0 __asm__("r0") = op;
    register const void *r1 __asm__("r1") = arg;
    __asm__ volatile("bkpt 0xAB" : "+r"(r0) : "r"(r1) : "memory");
    return r0;
}
void sks_write(const char *s) { sks_semihost(0x04, s); }
__attribute__((noreturn)) void sks_exit(int code)
{
    /* ADP_Stopped_ApplicationExit: QEMU exits with status 0; RunTimeErrorUnknown: 1 */
    sks_semihost(0x18, (const void *)(code == 0 ? 0x20026u : 0x20023u));
    for (;;) {}
}
__attribute__((noreturn)) void Reset_Handler(void)
{
#if defined(__ARM_FP)
    *(volatile uint32_t *)0xE000ED88u |= 0xFu << 20; /* CPACR: CP10, CP11 (the FPU) on */
    __asm__ volatile("dsb\n\tisb");
#endif
    uint32_t *s = &_sidata, *d = &_sdata;
    while (d < &_edata) *d++ = *s++;
    for (d = &_sbss; d < &_ebss;) *d++ = 0;
    sks_exit(main());
}
void Default_Handler(void) { sks_write("fault\n"); sks_exit(1); }
__attribute__((section(".isr_vector"), used)) void (*const sks_vectors[16])(void) = {
    (void (*)(void))&_estack, Reset_Handler, Default_Handler, Default_Handler, Default_Handler,
    Default_Handler, Default_Handler, 0, 0, 0, 0, Default_Handler, Default_Handler, 0,
    Default_Handler, Default_Handler};
/* newlib's libm may set errno through these; nothing here reads it */
int *__errno(void) { static int e; return &e; }
"""

_LINKER = """MEMORY { FLASH (rx) : ORIGIN = 0x00000000, LENGTH = 256K
         RAM (rwx)  : ORIGIN = 0x20000000, LENGTH = 16K }
_estack = ORIGIN(RAM) + LENGTH(RAM);
SECTIONS {
  .text : { KEEP(*(.isr_vector)) *(.text*) *(.rodata*) . = ALIGN(4); } > FLASH
  .ARM.exidx : { *(.ARM.exidx*) } > FLASH
  _sidata = LOADADDR(.data);
  .data : { _sdata = .; *(.data*) . = ALIGN(4); _edata = .; } > RAM AT > FLASH
  .bss (NOLOAD) : { _sbss = .; *(.bss*) *(COMMON) . = ALIGN(4); _ebss = .; } > RAM
}
"""

_PAINT = 0xA5A5A5A5


def _c_type(code):
    if code.fixed is not None:
        return code.fixed.io_type, code.fixed.fmt.io_bits
    return code.dtype, 32 if code.dtype == "float" else 64


def _literal(value, ctype):
    if ctype == "float":
        return float(np.float32(value)).hex() + "f"
    if ctype == "double":
        return float(value).hex()
    return str(int(value))


def _main_source(code, X):
    ctype, bits = _c_type(code)
    n, p, m = X.shape[0], code.n_features, code.n_outputs
    utype = f"uint{bits}_t"
    values = ",\n    ".join(", ".join(_literal(v, ctype) for v in row) for row in X)
    call = (f"sks_Y[i] = {code.function_name}(sks_X + i * {p});" if m == 1
            else f"{code.function_name}(sks_X + i * {p}, sks_Y + i * {m});")
    return f"""
#include <stddef.h>
#include <stdint.h>
#include "{code.function_name}.h"
void sks_write(const char *s);
extern uint32_t _ebss;
static const {ctype} sks_X[{n * p}] = {{
    {values}
}};
static {ctype} sks_Y[{n * m}];
static {ctype} sks_B[{m * 8}];

static void sks_hex(uint64_t u, int digits, char end)
{{
    char buf[20];
    for (int i = 0; i < digits; ++i) buf[i] = "0123456789abcdef"[(u >> (4 * (digits - 1 - i))) & 15u];
    buf[digits] = end;
    buf[digits + 1] = 0;
    sks_write(buf);
}}

int main(void)
{{
    uint32_t sp;
    __asm__ volatile("mov %0, sp" : "=r"(sp));
    /* main's frame is above sp and this loop pushes nothing: all below sp is free */
    for (volatile uint32_t *w = &_ebss; w < (uint32_t *)sp; ++w) *w = {_PAINT:#x}u;
    for (size_t i = 0; i < {n}; ++i) {{
        {call}
    }}
    uint32_t mismatches = 0;
    for (size_t i = 0; i < {n}; i += 8) {{
        size_t k = {n} - i < 8 ? {n} - i : 8;
        {code.batch_name}(sks_X + i * {p}, sks_B, k);
        for (size_t j = 0; j < k * {m}; ++j) {{
            {utype} a, b;
            __builtin_memcpy(&a, &sks_B[j], sizeof a);
            __builtin_memcpy(&b, &sks_Y[i * {m} + j], sizeof b);
            mismatches += a != b;
        }}
    }}
    const uint32_t *w = &_ebss;
    while (*w == {_PAINT:#x}u) ++w;
    sks_write("stack ");
    sks_hex(sp - (uint32_t)w, 8, '\\n');
    sks_write("batch_mismatches ");
    sks_hex(mismatches, 8, '\\n');
    for (size_t j = 0; j < {n * m}; ++j) {{
        {utype} u;
        __builtin_memcpy(&u, &sks_Y[j], sizeof u);
        sks_hex(u, {bits // 4}, '\\n');
    }}
    return 0;
}}
"""


class QemuRun:
    """Outputs and counts of one run in QEMU.

    Attributes
    ----------
    Y : ndarray of shape (n_states, n_outputs)
        The one-state function's outputs, in the code's type (bits as the
        target computed them).
    batch_mismatches : int
        Outputs of the batch entry point that differ from the one-state calls.
    stack : int
        Deepest stack below ``main``'s frame during the calls (bytes, library
        helpers and the call's return address included).
    instructions : ndarray of int
        Instructions executed by each one-state call, from entry to return.
    elf : str
        The linked image.
    """

    def __init__(self, Y, batch_mismatches, stack, instructions, elf):
        self.Y, self.batch_mismatches, self.stack = Y, batch_mismatches, stack
        self.instructions, self.elf = instructions, elf


def _count_calls(trace_path, entry, main_range):
    counts, inside, count = [], False, 0
    lo, hi = main_range
    with open(trace_path) as fh:
        for line in fh:
            if not line.startswith("Trace"):
                continue
            pc = int(line.split("[", 1)[1].split("/", 2)[1], 16)
            if not inside:
                if pc == entry:
                    inside, count = True, 1
            elif lo <= pc < hi:
                counts.append(count)
                inside = False
            else:
                count += 1
    return np.array(counts, dtype=np.int64)


def run_law(code, obj_path, tgt, X, directory, opt="-Os", timeout=300):
    """Link the law's object with the harness, run it in QEMU on the states ``X``, count instructions.

    Parameters
    ----------
    code : CCode
    obj_path : str
        The law's object file for ``tgt`` (:func:`~sktree_symbolic.embedded.build_object`).
    tgt : Target
    X : ndarray of shape (n_states, n_features)
        States in the code's type (floats, or the integers of a fixed-point law).
    directory : str
    timeout : float
        Wall-clock limit of the QEMU run, seconds.

    Returns
    -------
    QemuRun
    """
    require_tools(run=True)
    X = np.asarray(X)
    start = os.path.join(directory, "sks_startup.c")
    main = os.path.join(directory, "sks_main.c")
    ld = os.path.join(directory, "sks_link.ld")
    elf = os.path.join(directory, "sks_law.elf")
    with open(start, "w") as fh:
        fh.write(_STARTUP)
    with open(main, "w") as fh:
        fh.write(_main_source(code, X))
    with open(ld, "w") as fh:
        fh.write(_LINKER)
    _run([GCC, *tgt.cflags, *COMMON_FLAGS, opt, "-nostartfiles", "-T", ld, "-I", directory, start, main,
          obj_path, "-o", elf, "-Wl,--gc-sections", "-Wl,--start-group", "-lm", "-lc", "-lgcc",
          "-Wl,--end-group"], f"linking the QEMU harness for {tgt.name}")
    trace = os.path.join(directory, "sks_trace.log")
    printed = os.path.join(directory, "sks_output.txt")
    # Semihosting writes to the controlling terminal unless given a chardev: a file here.
    cmd = [QEMU, "-M", tgt.board, "-nographic", "-monitor", "none", "-serial", "none",
           "-chardev", f"file,id=sks,path={printed}",
           "-semihosting-config", "enable=on,target=native,chardev=sks", "-kernel", elf,
           "-singlestep", "-d", "exec,nochain", "-D", trace]
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, check=False)
    except subprocess.TimeoutExpired:
        raise RuntimeError(f"QEMU did not finish within {timeout} s (command: {' '.join(cmd)}).") from None
    if proc.returncode != 0:
        raise RuntimeError(f"QEMU exited with {proc.returncode} (command: {' '.join(cmd)}):\n"
                           f"{proc.stdout[-2000:]}{proc.stderr[-2000:]}")
    with open(printed) as fh:
        lines = fh.read().split()
    it = iter(lines)
    fields = {}
    for word in it:
        if word in ("stack", "batch_mismatches"):
            fields[word] = int(next(it), 16)
        else:
            break
    ctype, bits = _c_type(code)
    raw = np.array([int(v, 16) for v in lines[4:]], dtype=np.uint64)
    n, m = X.shape[0], code.n_outputs
    if raw.size != n * m:
        raise RuntimeError(f"QEMU printed {raw.size} outputs, expected {n * m}: {' '.join(lines[:8])}")
    if ctype == "float":
        Y = raw.astype(np.uint32).view(np.float32)
    elif ctype == "double":
        Y = raw.view(np.float64)
    else:
        Y = raw.astype({8: np.uint8, 16: np.uint16, 32: np.uint32}[bits]).view(
            {8: np.int8, 16: np.int16, 32: np.int32}[bits])
    table = symbols(elf)
    entry = table[code.function_name][0]
    main_lo, main_size = table["main"]
    counts = _count_calls(trace, entry, (main_lo, main_lo + main_size))
    os.remove(trace)  # large, and every number in it is in ``counts``
    return QemuRun(Y.reshape(n, m), fields["batch_mismatches"], fields["stack"], counts, elf)
