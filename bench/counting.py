"""How much a CasADi function computes: its arithmetic operations (the benchmarks' measure)."""

from __future__ import annotations

from collections import Counter

import casadi as ca

__all__ = ["arithmetic_operations"]

_ARITHMETIC_EXCLUDED = {ca.OP_INPUT, ca.OP_OUTPUT, ca.OP_CONST}


def arithmetic_operations(f: ca.Function) -> int:
    """Instructions that compute: all but reading inputs, writing outputs and constants."""
    counts = Counter(f.instruction_id(k) for k in range(f.n_instructions()))
    return sum(n for op, n in counts.items() if op not in _ARITHMETIC_EXCLUDED)
