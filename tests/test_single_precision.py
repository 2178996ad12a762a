"""A float build of the generated C and of the C runtime stays in single precision.

Built with ``-Dcasadi_real=float`` and ``-Wdouble-promotion -Wfloat-conversion -Werror``,
for the host and cross-compiled for a Cortex-M4F (hard float), whose objects must then
call no soft-double routine (``__aeabi_d*``) and no double ``<math.h>`` function; the
edits that make it so leave the double build's machine code as it was.
"""

from __future__ import annotations

import re
import subprocess
import tempfile
from pathlib import Path

import casadi as ca
import pytest
from helpers import ARM_INSTALL, require_program

from twr_symbolic import firmware, generated
from twr_symbolic.codegen import single_precision
from twr_symbolic.compiler import SINGLE_PRECISION_FLAGS, STRICT_FLAGS
from twr_symbolic.runtime.cloop import library_sources, runtime_sources

C_DIR = generated.artefacts() / "c"
# The generated C, the runtime's library and the firmware example (the host demo, a
# program of the host, is double throughout).
SOURCES = (C_DIR / "twr_generated.c", *library_sources(),
           runtime_sources() / "twr_firmware_example.c")  # fmt: skip
FLAGS = [*STRICT_FLAGS, *SINGLE_PRECISION_FLAGS, "-O2", f"-I{C_DIR}", f"-I{runtime_sources()}"]
CORTEX_M4F = [*firmware.TARGETS[0].flags]  # the Cortex-M4F row of make firmware
#: What a single-precision object must not call: the soft-double routines of the Arm
#: run-time ABI and the double math functions.
DOUBLE_ROUTINES = re.compile(
    r"^(__aeabi_(d\w+|f2d|[iu]2d|u?l2d)|(a?(cos|sin|tan)h?|atan2|exp|exp2|expm1|log|log10"
    r"|log1p|log2|pow|sqrt|cbrt|hypot|fabs|floor|ceil|round|trunc|fmod|fmin|fmax|copysign"
    r"|erfc?))$"
)


def _compile(cc: str, source: Path, out: Path, *flags: str) -> None:
    run = subprocess.run([cc, *FLAGS, *flags, "-c", str(source), "-o", str(out)],
                         capture_output=True, text=True)  # fmt: skip
    assert run.returncode == 0, run.stderr[-3000:]


@pytest.mark.parametrize("precision", ["float", "double"])
@pytest.mark.parametrize("source", SOURCES, ids=[s.name for s in SOURCES])
def test_the_host_build_has_no_hidden_conversion(source, precision, tmp_path):
    _compile("gcc", source, tmp_path / "x.o", f"-Dcasadi_real={precision}")


@pytest.mark.slow
def test_a_cortex_m4f_float_build_calls_no_double_routine(tmp_path):
    cc = require_program("arm-none-eabi-gcc", ARM_INSTALL)
    nm = require_program("arm-none-eabi-nm", ARM_INSTALL)
    needed = set()
    for source in SOURCES:
        out = tmp_path / (source.stem + ".o")
        _compile(cc, source, out, *CORTEX_M4F, "-Dcasadi_real=float")
        symbols = subprocess.run([nm, "-u", str(out)], capture_output=True, text=True, check=True)
        needed |= {line.split()[-1] for line in symbols.stdout.splitlines() if line.strip()}
    assert not {s for s in needed if DOUBLE_ROUTINES.match(s)}, sorted(needed)
    assert {"sinf", "cosf", "floorf"} <= needed  # the float math is there, by its float names
    # A double build does call them: the check can fail.
    rk4 = runtime_sources() / "twr_sample.c"  # the loops' RK4: cos and sin of the heading
    _compile(cc, rk4, tmp_path / "double.o", *CORTEX_M4F, "-Dcasadi_real=double")
    symbols = subprocess.run([nm, "-u", str(tmp_path / "double.o")], capture_output=True,
                             text=True, check=True).stdout  # fmt: skip
    assert "__aeabi_dmul" in symbols and " cos\n" in symbols


def _text_of(source: str, tmp: Path, name: str) -> bytes:
    path = tmp / f"{name}.c"
    path.write_text(source)
    subprocess.run(["gcc", "-std=c99", "-O2", "-c", str(path), "-o", str(tmp / f"{name}.o")],
                   check=True)  # fmt: skip
    subprocess.run(["objcopy", "-O", "binary", "--only-section=.text", str(tmp / f"{name}.o"),
                    str(tmp / f"{name}.bin")], check=True)  # fmt: skip
    return (tmp / f"{name}.bin").read_bytes()


def test_the_edits_leave_the_double_build_as_it_was(tmp_path):
    """CasADi's own C for two plants and the sensors, and the same C edited: the double
    objects' machine code is byte for byte the same; the edit casts every constant."""
    generator = ca.CodeGenerator("probe", {"with_header": False})
    for name in ("twr_plant_exact", "twr_plant_rigid", "twr_sensors"):
        generator.add(generated.load(name))
    with tempfile.TemporaryDirectory() as tmp:
        generator.generate(tmp + "/")
        raw = Path(tmp, "probe.c").read_text()
    edited = single_precision.clean_source(raw)
    assert re.search(r"[^)\w.]\d+\.\d*e[-+]\d+", edited.split("#endif", 1)[-1]) is None
    assert "TWR_MATH(sin)(" in edited and "TWR_MATH(cos)(" in edited
    assert _text_of(raw, tmp_path, "raw") == _text_of(edited, tmp_path, "edited")


def test_constants_float_cannot_hold_are_refused():
    with pytest.raises(ValueError, match="outside float's normal range"):
        single_precision.clean_source("#include <math.h>\nr = 1e300;\n")
    kept = "#include <math.h>\n/* 1.5 sin( */ int a01 = 199901; x = sin(2.) * s2;\n"
    edited = single_precision.clean_source(kept)
    assert edited.endswith(
        "/* 1.5 sin( */ int a01 = 199901; x = TWR_MATH(sin)(((casadi_real)2.)) * s2;\n"
    )
