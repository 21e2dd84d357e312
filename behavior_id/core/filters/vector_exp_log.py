"""``exp`` and ``log`` that LLVM vectorises: polynomials and bit casts, no libm call.

A loop of ``math.exp`` or ``math.log`` calls stays scalar (numba's LLVM has no vector libm),
and the soa step (:mod:`.soa_step`) spends ~37 of ~145 ns per vehicle-step in seven of them
(``log det E`` per model, ``exp`` per weight, ``log`` of the weights' sum). These inline into
its loops, which then vectorise. Both are within a few ulp of libm on their domains
(``tests/test_vector_exp_log.py`` checks millions of points against glibc's).

**exp**, for ``-708 <= x <= 709`` (0 below; the soa step takes ``x > UNDERFLOW = -700``): with
``k = round(x / ln 2)`` and ``r = x - k ln 2`` (Cody and Waite: ``ln 2`` in two parts, so
``k ln2_hi`` is exact), ``|r| <= ln 2 / 2`` and

    exp x = 2^k exp r,   exp r = sum_{i <= 13} r^i / i!   (the rest < 7e-18 relative).

``k`` is rounded by adding ``1.5 * 2^52`` (the sum's last bit is the unit), and ``2^k`` is
made from its bits, ``(k + 1023) << 52``.

**log**, for a positive normal float ``x = 2^e m`` with ``m`` in ``[sqrt(1/2), sqrt 2)``:

    log x = e ln 2 + log m,   log m = 2 atanh s = 2 sum_{i <= 11} s^(2i+1) / (2i+1),
    s = (m - 1) / (m + 1),   |s| <= 0.1716   (the rest < 1e-17 relative).

``e`` and ``m`` come from the bits of ``x``; the caller takes libm for zero, negative,
subnormal, infinite and NaN arguments (:func:`log_domain`).
"""

from __future__ import annotations

import math

from llvmlite import ir
from numba import njit, types
from numba.extending import intrinsic

_SHIFTER = 1.5 * 2.0**52  # x + this rounds x to an integer, which its low bits hold
_TWO_52 = 2.0**52
_LOG2E = 1.0 / math.log(2.0)
_LN2_HI = 6.93147180369123816490e-01  # fdlibm's split of ln 2: k * _LN2_HI is exact
_LN2_LO = 1.90821492927058770002e-10
_SQRT2 = math.sqrt(2.0)
_MANTISSA = (1 << 52) - 1
_EXPONENT_ONE = 1023 << 52  # the bits of 1.0
_EXPONENT_TWO_52 = 0x433 << 52  # the bits of 2^52
#: Smallest positive normal float: the least argument :func:`log` takes.
MIN_NORMAL = 2.2250738585072014e-308
#: Taylor coefficients 1 / i! of exp r (i = 0 .. 13).
_EXP_TERMS = tuple(1.0 / math.factorial(i) for i in range(14))
#: Coefficients 1 / (2i + 1) of atanh s / s in s^2 (i = 0 .. 11).
_ATANH_TERMS = tuple(1.0 / (2 * i + 1) for i in range(12))


@intrinsic
def _bits(typingctx, x):
    """The IEEE 754 bits of a float64 as an int64 (an LLVM ``bitcast``: no instruction)."""
    if x != types.float64:
        return None

    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], ir.IntType(64))

    return types.int64(types.float64), codegen


@intrinsic
def _from_bits(typingctx, b):
    """The float64 whose IEEE 754 bits are the int64 ``b`` (an LLVM ``bitcast``)."""
    if b != types.int64:
        return None

    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], ir.DoubleType())

    return types.float64(types.int64), codegen


@njit(inline="always")
def horner(terms, y):
    """``sum_i terms[i] y^i`` by Horner's rule (also the soa step's sin and cos series)."""
    p = terms[len(terms) - 1]
    for i in range(len(terms) - 2, -1, -1):
        p = p * y + terms[i]
    return p


@njit(inline="always")
def exp(x):
    """``e^x`` for ``-708 <= x <= 709`` (module docstring), 0 below; branch-free.

    Below -708 the value would be subnormal, and the reduction wrong (it gives -inf, NaN or
    huge negatives there): it is 0, as glibc's is below -745. Above 709 the value is wrong.
    """
    t = x * _LOG2E + _SHIFTER
    kf = t - _SHIFTER  # k = round(x / ln 2), as a float
    k = _bits(t) - _bits(_SHIFTER)  # and as an integer: the low bits of t
    r = (x - kf * _LN2_HI) - kf * _LN2_LO  # |r| <= ln 2 / 2
    value = horner(_EXP_TERMS, r) * _from_bits((k + 1023) << 52)  # exp r * 2^k
    return 0.0 if x < -708.0 else value


@njit(inline="always")
def log(x):
    """``ln x`` for a positive normal ``x`` (module docstring); branch-free."""
    b = _bits(x)
    m = _from_bits((b & _MANTISSA) | _EXPONENT_ONE)  # x = 2^e m, m in [1, 2)
    ef = _from_bits((b >> 52) | _EXPONENT_TWO_52) - (_TWO_52 + 1023.0)  # e, as a float
    big = m > _SQRT2  # m in [sqrt(1/2), sqrt 2): |s| <= 0.1716
    m = 0.5 * m if big else m
    ef = ef + 1.0 if big else ef
    s = (m - 1.0) / (m + 1.0)
    log_m = 2.0 * s * horner(_ATANH_TERMS, s * s)
    return ef * _LN2_HI + (ef * _LN2_LO + log_m)


@njit(inline="always")
def log_domain(x):
    """Whether :func:`log` takes ``x``: positive, normal and finite (not NaN)."""
    return (x >= MIN_NORMAL) & (x <= 1.7976931348623157e308)
