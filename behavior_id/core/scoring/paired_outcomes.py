"""Two policies on the same seeds: paired binary outcomes (crashed or not), compared.

For ``n`` seeds run under policy 1 and policy 2, the pairs fall into the 2 x 2 table

    a: both crash,   b: only policy 1 crashes,   c: only policy 2 crashes,   d: neither,

with crash rates ``p_1 = (a + b) / n`` and ``p_2 = (a + c) / n``. Only the discordant pairs
``b`` and ``c`` carry evidence of a difference.

* **McNemar's exact test** (:func:`mcnemar_less`): under equal crash rates each discordant pair
  is policy 1's alone with probability 1/2, ``b ~ Binomial(b + c, 1/2)``; the one-sided p-value
  of policy 1 crashing less is ``P(B <= b)``.
* **The difference's 95 % interval** (:func:`paired_difference`): Newcombe's hybrid score
  interval for paired data (Newcombe 1998, Stat. Med. 17:2635, method 10). With the Wilson
  intervals ``[l_1, u_1]`` and ``[l_2, u_2]`` of the two rates and the correlation of the
  pairs ``phi = C / sqrt((a + b)(c + d)(a + c)(b + d))`` (0 when a margin is 0), where
  ``C = a d - b c`` continuity-corrected as Newcombe does: ``C - n / 2`` above ``n / 2``,
  ``0`` between 0 and ``n / 2``, itself below 0,

      L = delta - sqrt((p_1 - l_1)^2 - 2 phi (p_1 - l_1)(u_2 - p_2) + (u_2 - p_2)^2),
      U = delta + sqrt((u_1 - p_1)^2 - 2 phi (u_1 - p_1)(p_2 - l_2) + (p_2 - l_2)^2),

  ``delta = p_1 - p_2``. Unlike the conditional interval on the discordant pairs, it does not
  collapse to a point when there are none.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import stats


@dataclass(frozen=True)
class PairedComparison:
    """Policy 1 against policy 2 on the same seeds.

    Attributes:
        n: Pairs (seeds run under both).
        both: ``a``, pairs where both crashed.
        only_first: ``b``, pairs where only policy 1 crashed.
        only_second: ``c``, pairs where only policy 2 crashed.
        difference: ``p_1 - p_2``.
        low, high: Its 95 % interval (Newcombe's method 10).
        p_first_less: McNemar's exact one-sided p-value of policy 1 crashing less.
    """

    n: int
    both: int
    only_first: int
    only_second: int
    difference: float
    low: float
    high: float
    p_first_less: float


def _outcomes(name: str, value: np.ndarray) -> np.ndarray:
    value = np.asarray(value)
    if value.ndim != 1 or not np.all((value == 0) | (value == 1)):
        raise ValueError(f"{name} must be a 1-D array of 0/1 (or bool) outcomes; got "
                         f"{value.tolist()[:8]}")
    return value.astype(bool)


def mcnemar_less(only_first: int, only_second: int) -> float:
    """McNemar's exact one-sided p-value ``P(B <= b)``, ``B ~ Binomial(b + c, 1/2)``.

    1 when there is no discordant pair.
    """
    m = int(only_first) + int(only_second)
    if m == 0:
        return 1.0
    return float(stats.binom.cdf(int(only_first), m, 0.5))


def wilson(k: int, n: int) -> tuple[float, float]:
    """Wilson 95 % score interval of a binomial proportion ``k / n``."""
    ci = stats.binomtest(int(k), int(n)).proportion_ci(0.95, method="wilson")
    return float(ci.low), float(ci.high)


def paired_difference(first: np.ndarray, second: np.ndarray) -> PairedComparison:
    """Compare paired 0/1 outcomes ``first[i]``, ``second[i]`` of the same seed ``i``.

    Raises:
        ValueError: If the arrays are not 1-D 0/1 outcomes of the same, non-zero length.
    """
    x, y = _outcomes("first", first), _outcomes("second", second)
    if x.shape != y.shape or x.size == 0:
        raise ValueError(f"first and second must pair the same seeds; got lengths {x.size} "
                         f"and {y.size}")
    n = x.size
    a, b = int(np.sum(x & y)), int(np.sum(x & ~y))
    c, d = int(np.sum(~x & y)), int(np.sum(~x & ~y))
    p1, p2 = (a + b) / n, (a + c) / n
    l1, u1 = wilson(a + b, n)
    l2, u2 = wilson(a + c, n)
    margins = (a + b) * (c + d) * (a + c) * (b + d)
    cross = a * d - b * c
    corrected = cross - n / 2 if cross > n / 2 else (0.0 if cross >= 0 else cross)
    phi = corrected / np.sqrt(float(margins)) if margins else 0.0
    delta = p1 - p2
    low = delta - np.sqrt(max((p1 - l1) ** 2 - 2 * phi * (p1 - l1) * (u2 - p2)
                              + (u2 - p2) ** 2, 0.0))
    high = delta + np.sqrt(max((u1 - p1) ** 2 - 2 * phi * (u1 - p1) * (p2 - l2)
                               + (p2 - l2) ** 2, 0.0))
    return PairedComparison(n=n, both=a, only_first=b, only_second=c, difference=delta,
                            low=float(low), high=float(high), p_first_less=mcnemar_less(b, c))
