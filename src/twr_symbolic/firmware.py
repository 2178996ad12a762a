"""``make firmware``: the controller library as static libraries a firmware project takes.

The generated C and the controller library (``runtime/c/twr_controller.c``) compiled in
single precision, optimised for size, for a Cortex-M4F (hard float,
``arm-none-eabi-gcc``) and for the host, each into ``<out>/<target>/libtwr_controller.a``
with the headers it needs in ``<out>/include``. The library links the estimators named
(default: the Kalman filter; the others are left out with ``-DTWR_LINK_<NAME>=0``).

The report: each function's code size (``nm -S``), own stack frame (GCC's
``-fstack-usage``) and worst-case stack (its deepest call chain in GCC's
``-fcallgraph-info``, the calls through the library's tables resolved to the functions
they can reach), and the flash and RAM of a product image: ``twr_firmware_example.c``
(start-up and the timer interrupt) linked with the library for the Cortex-M4F.

``python -m twr_symbolic.firmware [--out DIR] [--generated DIR] [--estimators LIST]``.
"""

from __future__ import annotations

import argparse
import re
import shutil
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

from . import layout
from .compiler import SINGLE_PRECISION_FLAGS, STRICT_FLAGS
from .errors import InputError

__all__ = ["DEFAULT_ESTIMATORS", "FLAGS", "TARGETS", "Target", "build", "link_flags", "main"]

#: How to install the cross toolchain (Debian and Ubuntu).
ARM_INSTALL = "apt-get install gcc-arm-none-eabi libnewlib-arm-none-eabi"


@dataclass(frozen=True)
class Target:
    """A build: its tool prefix (``arm-none-eabi-``, or none for the host) and flags."""

    name: str
    prefix: str
    flags: tuple[str, ...]


#: The builds of ``make firmware``. ``-ffp-contract=off``: no fused multiply-adds, so a
#: float build gives the host's bits.
TARGETS = (
    Target(
        "cortex-m4f", "arm-none-eabi-",
        ("-mcpu=cortex-m4", "-mthumb", "-mfpu=fpv4-sp-d16", "-mfloat-abi=hard"),
    ),
    Target("host", "", ()),
)  # fmt: skip
#: The library's flags besides the target's: single precision, sections for the
#: linker to drop what the image does not call, optimised for size.
FLAGS = (
    *STRICT_FLAGS, *SINGLE_PRECISION_FLAGS, "-Os", "-Dcasadi_real=float", "-ffp-contract=off",
    "-ffunction-sections", "-fdata-sections",
)  # fmt: skip
#: The estimators a firmware links unless told otherwise: the Kalman filter (the
#: complementary filter pulls in expf and the C library's errno, an EKF image is 38 KB).
DEFAULT_ESTIMATORS = ("kalman",)
_REPORT_FLAGS = ("-fstack-usage", "-fcallgraph-info=su")
_LIBRARY = ("twr_generated.c", "twr_controller.c", "twr_log.c")  # the generated first
_HEADERS = ("twr_generated.h", "twr_layout.h", "twr_defaults.h", "twr_controller.h", "twr_log.h")
_RUNTIME_HEADERS = ("twr_controller.h", "twr_log.h")
_EXAMPLE = "twr_firmware_example.c"
_LINK = ("-nostartfiles", "-Wl,--gc-sections", "-Wl,-e,main")


def link_flags(estimators) -> list[str]:
    """``-DTWR_LINK_<NAME>=0`` for each estimator not in ``estimators``."""
    known = layout.ESTIMATORS[1:]
    unknown = sorted(set(estimators) - set(known))
    if unknown or not estimators:
        raise InputError(
            f"the firmware links one or more of {', '.join(known)}; got "
            f"{', '.join(unknown) or 'none'}"
        )
    return [f"-DTWR_LINK_{name.upper()}=0" for name in known if name not in estimators]


def _tool(target: Target, name: str) -> str:
    path = shutil.which(target.prefix + name)
    if path is None:
        hint = f": {ARM_INSTALL}" if target.prefix else ""
        raise InputError(f"{target.prefix}{name} is not installed{hint}")
    return path


def _run(command: list[str]) -> str:
    result = subprocess.run(command, capture_output=True, text=True)
    if result.returncode != 0:
        raise InputError(f"{Path(command[0]).name} failed:\n{result.stderr.strip()}"[:4000])
    return result.stdout


def _sizes(nm: str, objects: list[Path]) -> dict[str, int]:
    sizes = {}
    for line in _run([nm, "-S", "--defined-only", *map(str, objects)]).splitlines():
        parts = line.split()
        if len(parts) == 4 and parts[2].lower() == "t":
            sizes[parts[3]] = int(parts[1], 16)
    return sizes


_NODE = re.compile(r'node: \{ title: "([^"]+)" label: "[^"]*?(\d+) bytes')
_EDGE = re.compile(r'edge: \{ sourcename: "([^"]+)" targetname: "([^"]+)"')


def _call_graph(objects: list[Path]) -> tuple[dict[str, int], dict[str, set[str]]]:
    """Each function's own stack frame and its callees, from GCC's ``.ci`` files (a
    static function is named ``file:name``; a call through a pointer ``__indirect_call``)."""
    frames, calls = {}, {}
    for ci in (o.with_suffix(".ci") for o in objects):
        text = ci.read_text()
        frames.update((name, int(size)) for name, size in _NODE.findall(text))
        for source, target in _EDGE.findall(text):
            calls.setdefault(source, set()).add(target)
    return frames, calls


def _table_functions(estimators) -> set[str]:
    """What the controller library calls through its tables: the laws' pairs and the
    linked estimators' functions, with their sparsity queries."""
    names = set()
    for controller in layout.CONTROLLERS:
        for law in layout.LAWS[controller]:
            k_of_gains, apply = layout.lumped_names(law)
            names |= {k_of_gains, apply, f"{k_of_gains}_sparsity_out"}
    for estimator in estimators:
        init, step = layout.estimator_functions(estimator)
        names |= {init, step, f"{step}_sparsity_in"}
    return names


def _worst_stacks(frames, calls, indirect: set[str], names) -> tuple[dict[str, int], set[str]]:
    """The deepest chain of frames of each of ``names``, and the callees on them outside
    the objects (the C library's), which count as 0."""
    outside, memo = set(), {}

    def worst(name: str, active: frozenset) -> int:
        if name in memo:
            return memo[name]
        if name not in frames:
            outside.add(name)
            return 0
        if name in active:
            raise InputError(f"recursion through {name}: no bound on the stack")
        callees = set()
        for callee in calls.get(name, ()):
            callees |= indirect if callee == "__indirect_call" else {callee}
        deepest = max((worst(c, active | {name}) for c in callees), default=0)
        memo[name] = frames[name] + deepest
        return memo[name]

    return {name: worst(name, frozenset()) for name in names if name in frames}, outside


def _image(
    target: Target,
    cc: str,
    size: str,
    folder: Path,
    include: Path,
    library: Path,
    runtime_c: Path,
    flags: list[str],
    estimator: str,
    log: bool = False,
) -> tuple[int, int]:
    """(flash, RAM) in bytes of the example firmware, on ``estimator``, linked with the
    library; with ``log``, writing the robot's log too."""
    image = folder / f"twr_firmware_example{'_log' if log else ''}.elf"
    _run([cc, *target.flags, *FLAGS, *flags, f"-DESTIMATOR={estimator.upper()}",
          f"-DLOG={int(log)}", f"-I{include}", *_LINK, str(runtime_c / _EXAMPLE), str(library),
          "-lm", "-o", str(image)])  # fmt: skip
    text, data, bss = (int(v) for v in _run([size, str(image)]).splitlines()[1].split()[:3])
    return text + data, data + bss


def build(out: Path, generated_c: Path, runtime_c: Path, estimators=DEFAULT_ESTIMATORS) -> str:
    """Build every target into ``out``; the report (a Markdown table per target)."""
    flags = link_flags(estimators)
    for target in TARGETS:  # every tool found before anything is written
        for name in ("gcc", "ar", "nm", "size"):
            _tool(target, name)
    include = out / "include"
    include.mkdir(parents=True, exist_ok=True)
    for header in _HEADERS:
        source = (runtime_c if header in _RUNTIME_HEADERS else generated_c) / header
        shutil.copyfile(source, include / header)
    sources = [generated_c / _LIBRARY[0], *(runtime_c / name for name in _LIBRARY[1:])]
    indirect = _table_functions(estimators)
    lines = []
    for target in TARGETS:
        cc, ar, nm = (_tool(target, name) for name in ("gcc", "ar", "nm"))
        folder = out / target.name
        folder.mkdir(parents=True, exist_ok=True)
        objects = []
        for source in sources:
            obj = folder / (source.stem + ".o")
            _run([cc, *target.flags, *FLAGS, *flags, *_REPORT_FLAGS, f"-I{include}", "-c",
                  str(source), "-o", str(obj)])  # fmt: skip
            objects.append(obj)
        library = folder / "libtwr_controller.a"
        library.unlink(missing_ok=True)
        _run([ar, "rcs", str(library), *map(str, objects)])
        sizes = _sizes(nm, objects)
        shown = sorted(name for name in sizes if name.startswith("twr_controller_"))
        shown += sorted(n for n in indirect if n in sizes and "sparsity" not in n)
        stacks, outside = _worst_stacks(*_call_graph(objects), indirect, shown)
        frames = _call_graph(objects)[0]
        lines += [
            f"{target.name}: {library} (single precision; estimators: {', '.join(estimators)})",
            "",
            "| function | code [B] | own stack frame [B] "
            "| worst-case stack, the C library's frames not counted [B] |",
            "|---|---|---|---|",
            *(
                f"| `{name}` | {sizes[name]} | {frames.get(name, 0)} | {stacks.get(name, 0)} |"
                for name in shown
            ),
            f"| all of {', '.join(o.name for o in objects)} | {sum(sizes.values())} | — | — |",
            "",
            f"Worst-case stacks count the C library's {', '.join(sorted(outside))} as 0 B "
            "(newlib's atan2f, in start, takes 32 B more). An interrupt that calls the step "
            "adds its own frame and the exception frame the core pushes (32 B, 104 B with "
            "the FPU's registers). A generated function that only jumps to its body shows a "
            "few bytes of code: the linked image below is the flash a firmware needs.",
        ]
        if target.prefix:
            flash, ram = _image(target, cc, _tool(target, "size"), folder, include, library,
                                runtime_c, flags, estimators[0])  # fmt: skip
            logged = _image(target, cc, _tool(target, "size"), folder, include, library,
                            runtime_c, flags, estimators[0], log=True)  # fmt: skip
            lines.append(
                f"Linked with {_EXAMPLE} (on the {estimators[0]} estimator; its start-up and "
                "timer interrupt, without a vector table or C start-up code) and the C library: "
                f"{flash} B of flash (code, constants, initial data), {ram} B of RAM "
                "(the controller's record included), besides the stack. Writing the robot's "
                f"log as well (LOG=1): {logged[0]} B of flash, {logged[1]} B of RAM."
            )
        lines.append("")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m twr_symbolic.firmware", description=__doc__.splitlines()[0]
    )
    parser.add_argument(
        "--out", type=Path, default=Path("build/firmware"), metavar="DIR",
        help="where the libraries and headers go (default: build/firmware)",
    )  # fmt: skip
    parser.add_argument(
        "--generated", type=Path, default=None, metavar="DIR",
        help="the generated folder (default: the one found)",
    )  # fmt: skip
    parser.add_argument(
        "--estimators", default=",".join(DEFAULT_ESTIMATORS), metavar="LIST",
        help="the estimators the library links, comma-separated, of "
        f"{', '.join(layout.ESTIMATORS[1:])} (default: {','.join(DEFAULT_ESTIMATORS)})",
    )  # fmt: skip
    args = parser.parse_args(argv)
    from .runtime import artefacts
    from .runtime.cloop import runtime_sources

    try:
        generated_c = artefacts.artefacts(args.generated) / "c"
        estimators = tuple(name.strip() for name in args.estimators.split(",") if name.strip())
        print(build(args.out, generated_c, runtime_sources(), estimators), end="")
    except InputError as error:
        print(f"twr-symbolic firmware: error: {error}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
