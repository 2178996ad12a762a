"""Firmware benchmark: the controller library on an emulated Cortex-M4F.

Instructions per control step, counted exactly from QEMU's execution trace: the image
``bench/c/firmware_counts.c`` (the library, the generated C, the start-up of the
tests' ``mps2-an386`` board) runs each region between two empty marker functions, and
QEMU (``-singlestep -d exec,nochain``: every instruction its own block, each execution
logged) writes the address of every instruction it executes. A region's count is the
instructions from the first marker's first instruction to the second's, less the count
of an empty region (the markers' own); it includes the call of the library function
with its arguments, and instructions an IT block skips (the core issues them too).

Cycles are an estimate from the same trace: each executed instruction weighted by the
Cortex-M4 Technical Reference Manual's timing (1 cycle for ALU and most FPU
operations, 2 for a load or store or 1 when it follows one, 1 + N for a multiple
load or store of N registers, 3 for VMLA/VFMA-type, 14 for VDIV and VSQRT, 2-12 for
an integer divide), plus 1 to 3 cycles of pipeline refill per taken branch, call or
return, with memory at zero wait states. Low and high bounds of that model (an
instruction an IT block skips is charged in full, where the core takes one cycle); it
leaves out FPU result stalls and flash wait states, so a part with slow flash and no cache is
slower: measure with the DWT cycle counter on the hardware.

Flash and stack are ``make firmware``'s report (``twr_symbolic.firmware``): each
function's code and worst-case stack, and the flash of a product image.

Part of ``make bench``; ``python bench/bench_firmware.py [--quick]`` prints this section
alone. Without the cross compiler or QEMU it says how to install them.
"""

from __future__ import annotations

import re
import shutil
import subprocess
import tempfile
from collections import Counter
from pathlib import Path

from bench_codegen import section_main

from twr_symbolic import firmware, generated
from twr_symbolic.runtime.cloop import runtime_sources

ROOT = Path(__file__).resolve().parents[1]
MPS2 = ROOT / "tests" / "c" / "mps2"
PROGRAM = ROOT / "bench" / "c" / "firmware_counts.c"
QEMU = [
    "qemu-system-arm", "-machine", "mps2-an386", "-cpu", "cortex-m4", "-nographic",
    "-monitor", "none", "-serial", "none", "-chardev", "stdio,id=con,signal=off",
    "-semihosting-config", "enable=on,target=native,chardev=con",
]  # fmt: skip
#: The optimisation levels measured: the firmware's (size) and -O2 (speed).
LEVELS = ("-Os", "-O2")
MHZ = 168  # a common Cortex-M4F clock (STM32F4), for the time per step
GOALS = {"backstepping step none": 150, "backstepping step kalman": 500}


def _image(folder: Path, level: str) -> Path:
    c_dir = generated.artefacts() / "c"
    flags = [level if flag == "-Os" else flag for flag in firmware.FLAGS]
    image = folder / f"counts{level}.elf"
    subprocess.run(
        ["arm-none-eabi-gcc", *firmware.TARGETS[0].flags, *flags, f"-I{c_dir}",
         f"-I{runtime_sources()}", f"-I{MPS2}", "-nostartfiles", "-T", str(MPS2 / "mps2_an386.ld"),
         "-Wl,--gc-sections", str(MPS2 / "startup.c"), str(MPS2 / "semihost.c"), str(PROGRAM),
         str(runtime_sources() / "twr_controller.c"), str(c_dir / "twr_generated.c"), "-lm",
         "-o", str(image)],
        check=True, capture_output=True, text=True,
    )  # fmt: skip
    return image


def _disassembly(image: Path) -> dict[int, tuple[int, str, str]]:
    """Address → (size in bytes, mnemonic, operands) of every instruction."""
    text = subprocess.run(["arm-none-eabi-objdump", "-d", str(image)], capture_output=True,
                          text=True, check=True).stdout  # fmt: skip
    table = {}
    for line in text.splitlines():  # "  170:\t4770      \tbx\tlr": the encoding gives the size
        match = re.match(r"\s*([0-9a-f]+):\t((?:[0-9a-f]{4} ?)+)\s*\t(\S+)\s*(.*)", line)
        if match:
            size = len(match.group(2).replace(" ", "")) // 2
            table[int(match.group(1), 16)] = (size, match.group(3), match.group(4))
    return table


def _registers(operands: str) -> int:
    """Registers in a list such as {r4, r5, lr} or {s16-s23}."""
    inside = operands[operands.find("{") + 1 : operands.find("}")]
    count = 0
    for item in inside.split(","):
        bounds = re.findall(r"\d+", item)
        count += int(bounds[1]) - int(bounds[0]) + 1 if "-" in item and len(bounds) == 2 else 1
    return count


def _cycles(mnemonic: str, operands: str, after_memory: bool) -> tuple[int, int]:
    """(low, high) cycles of one instruction, without a branch's refill."""
    m = mnemonic.split(".")[0].lower()
    if m in ("push", "pop", "ldm", "stm", "ldmia", "stmia", "stmdb", "vpush", "vpop",
             "vldmia", "vstmia", "vstmdb", "vldm", "vstm"):  # fmt: skip
        n = _registers(operands)
        return 1 + n, 1 + n
    if m in ("ldrd", "strd"):
        return 3, 3
    if m.startswith(("ldr", "str", "vldr", "vstr")):
        return (1, 2) if after_memory else (2, 2)
    if m in ("vdiv", "vsqrt"):
        return 14, 14
    if m in ("vmla", "vmls", "vnmla", "vnmls", "vfma", "vfms", "vfnma", "vfnms"):
        return 3, 3
    if m in ("sdiv", "udiv"):
        return 2, 12
    if m == "it" or m.startswith("it"):
        return 0, 1
    return 1, 1


def _regions(trace: Path, begin: int, end: int, table) -> list[tuple[int, int, int]]:
    """(instructions, low cycles, high cycles) of each region, in order."""
    regions, inside = [], False
    count = low = high = 0
    previous, after_memory = None, False
    with trace.open() as lines:
        for line in lines:
            if not line.startswith("Trace"):
                continue
            pc = int(line.split("[", 1)[1].split("/", 2)[1], 16)
            if pc == begin and not inside:
                inside, count, low, high, previous, after_memory = True, 0, 0, 0, None, False
            elif pc == end and inside:
                inside = False
                regions.append((count, low, high))
                continue
            if not inside:
                continue
            size, mnemonic, operands = table[pc]
            if previous is not None and pc != previous[0] + previous[1]:  # taken transfer
                low, high = low + 1, high + 3
            a, b = _cycles(mnemonic, operands, after_memory)
            count, low, high = count + 1, low + a, high + b
            after_memory = mnemonic.lower().startswith(("ldr", "str", "vldr", "vstr"))
            previous = (pc, size)
    return regions


def _count(folder: Path, level: str) -> dict[str, dict]:
    image = _image(folder, level)
    symbols = subprocess.run(["arm-none-eabi-nm", str(image)], capture_output=True, text=True,
                             check=True).stdout  # fmt: skip
    address = {s.split()[2]: int(s.split()[0], 16) for s in symbols.splitlines() if
               len(s.split()) == 3}  # fmt: skip
    trace = folder / f"trace{level}.log"
    run = subprocess.run([*QEMU, "-singlestep", "-d", "exec,nochain", "-D", str(trace),
                          "-kernel", str(image)], capture_output=True, text=True,
                         timeout=600, check=True)  # fmt: skip
    names = run.stdout.splitlines()
    regions = _regions(trace, address["bench_begin"], address["bench_end"], _disassembly(image))
    trace.unlink()
    if len(names) != len(regions):
        raise RuntimeError(f"{len(names)} region names but {len(regions)} regions in the trace")
    grouped: dict[str, list] = {}
    for name, region in zip(names, regions):
        grouped.setdefault(name, []).append(region)
    empty = Counter(r[0] for r in grouped.pop("empty"))
    overhead = min(empty)  # the markers' own instructions (their cycles likewise)
    empty_cycles = (
        min(r[1] for r in regions if r[0] == overhead),
        min(r[2] for r in regions if r[0] == overhead),
    )
    figures = {}
    for name, rows in grouped.items():
        counts = [r[0] - overhead for r in rows]
        figures[name] = {
            "instructions": (min(counts), max(counts)),
            "cycles": (
                min(r[1] for r in rows) - empty_cycles[0],
                max(r[2] for r in rows) - empty_cycles[1],
            ),
        }
    return {"overhead": overhead, "regions": figures}


def measure(quick: bool) -> dict:
    """The counts at each level, and make firmware's report (``quick`` counts -Os only)."""
    missing = [tool for tool in ("arm-none-eabi-gcc", "qemu-system-arm") if not shutil.which(tool)]
    if missing:
        return {"missing": missing}
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        counts = {level: _count(folder, level) for level in (LEVELS[:1] if quick else LEVELS)}
        out = folder / "firmware"
        report = firmware.build(out, generated.artefacts() / "c", runtime_sources())
    report = report.split("\nhost:")[0].replace(str(out), "build/firmware")
    return {"counts": counts, "report": report}


def section(data: dict) -> str:
    """This benchmark's part of docs/benchmarks.md."""
    lines = ["## Firmware (the controller library on an emulated Cortex-M4F)", ""]
    if "missing" in data:
        return "\n".join([*lines, f"Not measured: {', '.join(data['missing'])} not installed "
                          f"({firmware.ARM_INSTALL} qemu-system-arm).", ""])  # fmt: skip
    levels = list(data["counts"])
    lines += [
        "Single precision (`-Dcasadi_real=float`), arm-none-eabi-gcc, QEMU `mps2-an386`. "
        "Instructions per call, exact, from QEMU's execution trace (min-max over 8 samples; "
        "the call with its arguments included, the markers' own "
        f"{data['counts'][levels[0]]['overhead']} instructions removed); cycles estimated "
        "from the executed instructions with the Cortex-M4's timing (zero wait states, "
        f"1-3 cycles per taken branch), µs at {MHZ} MHz. `laws`: the generated pitch and "
        "yaw laws alone, `direct` in the gains (c or K) or `lumped` in k (what the "
        "library calls); `step none`: `twr_controller_act` (laws, mixing, clipping, the "
        "fall check); `step <estimator>`: `twr_controller_step` (checks, estimator, act).",
        "",
        "| controller | part | " + " | ".join(
            f"instructions {lv} | cycles {lv} | µs {lv}" for lv in levels) + " | goal |",
        "|---|---|" + "---|---|---|" * len(levels) + "---|",
    ]  # fmt: skip
    names = list(data["counts"][levels[0]]["regions"])
    for name in names:
        controller, part = name.split(" ", 1)
        cells = []
        for level in levels:
            region = data["counts"][level]["regions"][name]
            (i_lo, i_hi), (c_lo, c_hi) = region["instructions"], region["cycles"]
            instructions = f"{i_lo}" if i_lo == i_hi else f"{i_lo}-{i_hi}"
            cells.append(f"{instructions} | {c_lo}-{c_hi} | {c_lo / MHZ:.2f}-{c_hi / MHZ:.2f}")
        goal = GOALS.get(name)
        worst = data["counts"][levels[0]]["regions"][name]["instructions"][1]
        verdict = "—" if goal is None else f"≤ {goal}: {'holds' if worst <= goal else 'missed'}"
        lines.append(f"| {controller} | {part} | " + " | ".join(cells) + f" | {verdict} |")
    lines += [
        "",
        f"The goals are judged at {levels[0]}, the firmware's build. One 1 kHz period is "
        f"{MHZ * 1000} cycles at {MHZ} MHz.",
        "",
        "`make firmware` (estimators linked: "
        f"{', '.join(firmware.DEFAULT_ESTIMATORS)}; goals: the controller and estimator in "
        "≤ 6 KB of flash, the record in ≤ 512 B of RAM, a step in ≤ 512 B of stack):",
        "",
        data["report"].strip(),
        "",
    ]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    return section_main(measure, section, __doc__.splitlines()[0], argv)


if __name__ == "__main__":
    raise SystemExit(main())
