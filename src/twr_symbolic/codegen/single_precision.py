"""CasADi's C made to stay in single precision when compiled with ``-Dcasadi_real=float``.

CasADi's code generator prints every constant as a double literal (``2.`` or
``1.8839932401982878e-02``, whatever its ``casadi_real`` option) and every math call by
its double name (``sin``, ``cos``, ``fabs`` in ``casadi_fabs``, …): in a float build
each such line becomes a software double routine on a single-precision FPU. Two
token-level edits, neutral for the double build (the same operations, so the same
bits):

* each floating constant c becomes ``((casadi_real)c)``: rounded once, at compile time,
  from the double CasADi holds to the build's precision, so it never promotes the other
  operand;
* each call of a C99 ``<math.h>`` function f becomes ``TWR_MATH(f)(…)``: f in a double
  build, ``f##f`` (``sinf``, ``cosf``, …) when ``casadi_real`` is ``float``. The
  precision is read from ``casadi_real`` itself by token pasting, so
  ``-Dcasadi_real=float`` stays the one switch, and a build may define ``TWR_MATH`` to
  take its math elsewhere.

C99's ``<tgmath.h>`` would do the second edit, but newlib 3.3 (the Debian package
``libnewlib-arm-none-eabi``) lacks the long double complex functions GCC's
``tgmath.h`` names, so it does not build for arm-none-eabi. Comments, strings,
identifiers and integer literals are left alone.
"""

from __future__ import annotations

import re

__all__ = ["MACROS", "clean_header", "clean_source", "constant"]

#: The largest float, and the smallest normal one: a constant outside would become inf
#: or lose its precision in a float build.
_FLT_MAX, _FLT_MIN = 3.4028234663852886e38, 1.1754943508222875e-38

#: The real functions of C99 §7.12 (every one CasADi prints, and more).
_MATH = frozenset(
    "acos asin atan atan2 cos sin tan acosh asinh atanh cosh sinh tanh exp exp2 expm1 "
    "frexp ilogb ldexp log log10 log1p log2 logb modf scalbn scalbln cbrt fabs hypot pow "
    "sqrt erf erfc lgamma tgamma ceil floor nearbyint rint lrint llrint round lround "
    "llround trunc fmod remainder remquo copysign nextafter fdim fmax fmin fma".split()
)

#: ``TWR_MATH`` and ``TWR_SINGLE_PRECISION`` from the type of ``casadi_real``.
MACROS = """\
/* Math in the precision of casadi_real: TWR_MATH(sin) is sinf when compiled with
 * -Dcasadi_real=float, sin otherwise; every constant is cast to casadi_real. */
#ifndef TWR_MATH
#ifndef casadi_real
#define casadi_real double
#endif
#define TWR_REAL_KIND_float 1
#define TWR_REAL_KIND_double 2
#define TWR_REAL_KIND_(type) TWR_REAL_KIND_##type
#define TWR_REAL_KIND(type) TWR_REAL_KIND_(type)
#if TWR_REAL_KIND(casadi_real) == 1
#define TWR_SINGLE_PRECISION 1
#define TWR_MATH(name) name##f
#else
#define TWR_SINGLE_PRECISION 0
#define TWR_MATH(name) name
#endif
#endif
"""

_TOKEN = re.compile(
    r"""(?P<comment>/\*.*?\*/|//[^\n]*)
      | (?P<string>"(?:\\.|[^"\\\n])*"|'(?:\\.|[^'\\\n])*')
      | (?P<ident>[A-Za-z_]\w*)(?=(?P<call>\s*\())?
      | (?P<number>\.?\d(?:[eEpP][-+]|[\w.])*)""",
    re.S | re.X,
)


def _is_floating(literal: str) -> bool:
    return literal[:2].lower() != "0x" and ("." in literal or "e" in literal.lower())


def _edit(match: re.Match) -> str:
    text = match.group(0)
    if match.group("number") is not None and _is_floating(text):
        if text[-1] in "fFlL":
            raise ValueError(f"a suffixed floating constant {text!r} in CasADi's output")
        value = abs(float(text))
        if value > _FLT_MAX or 0 < value < _FLT_MIN:
            raise ValueError(
                f"the constant {text} is outside float's normal range: a float build "
                "would make it inf, or a denormal"
            )
        return f"((casadi_real){text})"
    if match.group("ident") is not None and match.group("call") is not None and text in _MATH:
        return f"TWR_MATH({text})"
    return text


def _cast(text: str) -> str:
    return _TOKEN.sub(_edit, text)


def clean_source(source: str) -> str:
    """The generated C with its constants cast and its math in ``casadi_real``'s precision."""
    include = "#include <math.h>\n"
    if source.count(include) != 1:
        raise ValueError("expected one #include <math.h> in CasADi's output")
    head, tail = source.split(include)
    return head + include + "\n" + MACROS + _cast(tail)


def clean_header(header: str) -> str:
    """The header with the same ``TWR_MATH`` macros (for code that includes it)."""
    marker = "#ifndef casadi_real\n"
    if marker not in header:
        raise ValueError("no default of casadi_real in the header")
    return header.replace(marker, MACROS + "\n" + marker, 1)


def constant(value: float) -> str:
    """A floating constant as the generated C writes it: ``((casadi_real)<repr>)``."""
    return _cast(repr(float(value)))
