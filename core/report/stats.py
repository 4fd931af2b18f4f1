"""Statistics the report shows: acceptance intervals and reviewer agreement.

Acceptance of a sweep cell is a binomial share (``accepted`` of ``trials``); its 95 %
interval is Wilson's score interval (scipy), which stays inside [0, 1] and is not empty at 0
or ``trials`` accepted, unlike the normal approximation.

Agreement of a reviewer with the screening: each trial the reviewer decided is a pair
(screening passed or failed, reviewer approved or rejected), counted in a 2 x 2 confusion
matrix ``[[pass & approve, pass & reject], [fail & approve, fail & reject]]``. Cohen's kappa
is ``(p_o - p_e) / (1 - p_e)`` with ``p_o`` the share of pairs that agree (pass-approve,
fail-reject) and ``p_e`` the agreement expected by chance from the two margins; it is
undefined (``None``) when ``p_e = 1``: both sides used a single class (a reviewer who only
approved trials that all passed), where agreement says nothing beyond the margins.
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np
from scipy.stats import binomtest

from lim.core.base.errors import BadInput
from lim.core.screening.agreement import kappa_of


def wilson_interval(successes: int, trials: int, confidence: float = 0.95
                    ) -> tuple[float, float]:
    """Wilson score interval of a binomial share.

    Parameters
    ----------
    successes, trials : int
        ``0 <= successes <= trials``, ``trials >= 1``.
    confidence : float
        In (0, 1).

    Returns
    -------
    (low, high) : tuple of float, within [0, 1]
    """
    if trials < 1 or not 0 <= successes <= trials:
        raise BadInput(f"need 0 <= successes <= trials and trials >= 1, got {successes} of "
                       f"{trials}", param="trials", value=trials)
    ci = binomtest(int(successes), int(trials)).proportion_ci(confidence, method="wilson")
    return float(ci.low), float(ci.high)


def confusion(pairs: Iterable[tuple[bool, str]]) -> np.ndarray:
    """The 2 x 2 confusion matrix of (screening passed, verdict) pairs.

    Parameters
    ----------
    pairs : iterable of (bool, str)
        ``(passed, "approve" | "reject")``.

    Returns
    -------
    ndarray of int, shape (2, 2)
        Rows: passed, failed; columns: approve, reject.
    """
    m = np.zeros((2, 2), dtype=int)
    for passed, verdict in pairs:
        if verdict not in ("approve", "reject"):
            raise BadInput(f"expected approve or reject, got {verdict!r}", param="pairs",
                           value=verdict)
        m[0 if passed else 1, 0 if verdict == "approve" else 1] += 1
    return m


def cohen_kappa(matrix: np.ndarray) -> float | None:
    """Cohen's kappa of a 2 x 2 agreement matrix (module docstring); ``None`` when
    undefined (no pairs, or chance agreement 1)."""
    return kappa_of(np.asarray(matrix, dtype=float).tolist())  # one kappa in lim
