"""``make firmware``: the controller library as static libraries a firmware project takes.

The generated C and the controller library (``runtime/c/twr_controller.c``) compiled in
single precision for a Cortex-M4F (hard float, ``arm-none-eabi-gcc``) and for the
host, each into ``<out>/<target>/libtwr_controller.a`` with the headers it needs in
``<out>/include``, and a table of the code size and stack frame of the library's
functions (``nm -S`` and GCC's ``-fstack-usage``).

``python -m twr_symbolic.firmware [--out DIR] [--generated DIR]``.
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

from .compiler import SINGLE_PRECISION_FLAGS, STRICT_FLAGS
from .errors import InputError

__all__ = ["TARGETS", "Target", "build", "main"]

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
_FLAGS = (
    *STRICT_FLAGS, *SINGLE_PRECISION_FLAGS, "-O2", "-Dcasadi_real=float", "-ffp-contract=off",
    "-ffunction-sections", "-fdata-sections", "-fstack-usage",
)  # fmt: skip
_LIBRARY = ("twr_generated.c", "twr_controller.c")
_HEADERS = ("twr_generated.h", "twr_layout.h", "twr_defaults.h", "twr_controller.h")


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


def _frames(objects: list[Path]) -> dict[str, int]:
    frames = {}
    for su in (o.with_suffix(".su") for o in objects):
        for line in su.read_text().splitlines():
            where, size, _ = line.split("\t")
            frames[where.rsplit(":", 1)[-1]] = int(size)
    return frames


def build(out: Path, generated_c: Path, runtime_c: Path) -> str:
    """Build every target into ``out``; the report (a Markdown table per target)."""
    include = out / "include"
    include.mkdir(parents=True, exist_ok=True)
    for header in _HEADERS:
        source = (runtime_c if header == "twr_controller.h" else generated_c) / header
        shutil.copyfile(source, include / header)
    sources = [generated_c / _LIBRARY[0], runtime_c / _LIBRARY[1]]
    lines = []
    for target in TARGETS:
        cc, ar, nm = (_tool(target, name) for name in ("gcc", "ar", "nm"))
        folder = out / target.name
        folder.mkdir(parents=True, exist_ok=True)
        objects = []
        for source in sources:
            obj = folder / (source.stem + ".o")
            _run([cc, *target.flags, *_FLAGS, f"-I{include}", "-c", str(source), "-o", str(obj)])
            objects.append(obj)
        library = folder / "libtwr_controller.a"
        library.unlink(missing_ok=True)
        _run([ar, "rcs", str(library), *map(str, objects)])
        sizes, frames = _sizes(nm, objects), _frames(objects)
        shown = sorted(name for name in sizes if name.startswith("twr_controller_"))
        shown += ["twr_kalman_step", "twr_complementary_step", "twr_ekf_step"]
        lines += [
            f"{target.name}: {library} (single precision)",
            "",
            "| function | code [B] | own stack frame [B] |",
            "|---|---|---|",
            *(f"| `{name}` | {sizes.get(name, 0)} | {frames.get(name, 0)} |" for name in shown),
            f"| all of {', '.join(o.name for o in objects)} | {sum(sizes.values())} | — |",
            "",
        ]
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
    args = parser.parse_args(argv)
    from .runtime import artefacts
    from .runtime.cloop import runtime_sources

    try:
        generated_c = artefacts.artefacts(args.generated) / "c"
        print(build(args.out, generated_c, runtime_sources()), end="")
    except InputError as error:
        print(f"twr-symbolic firmware: error: {error}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
