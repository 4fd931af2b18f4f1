"""Seed blocks of the statistical tests, and ``LIM_TEST_BLOCK`` to rotate them.

A statistical test (one that compares acceptance rates or model fits; marked ``accuracy``)
draws its trials from a *seed block*: a first seed that is a multiple of :data:`STRIDE`
(1000), with fewer than :data:`STRIDE` seeds from there, so blocks never share a seed. (The
fixed offsets the library adds for its own sets, the batch's combined trials from 1,000,000
and 2,000,000 on and the design's check set from 700,000 on, keep those disjoint too.)

By default a test runs on the block it states (``block(9000)``), or on the blocks it states
(``blocks(7000, 14000, 21000)``). With ``LIM_TEST_BLOCK=K`` (a first seed, a multiple of
:data:`STRIDE`) every statistical test runs on block ``K`` instead, and a test that loops
over ``m`` blocks runs on ``K, K + STRIDE, ..., K + (m - 1) * STRIDE`` (no test loops over
more than :data:`MAX_BLOCKS`, so values of ``K`` that are ``MAX_BLOCKS * STRIDE`` apart give
disjoint seeds to every test). A claim a test makes holds on any block::

    LIM_TEST_BLOCK=100000 pytest -m accuracy -p no:randomly

The blocks each test was tuned on and the blocks it was checked on afterwards are in its
docstring.
"""

from __future__ import annotations

import os

ENV = "LIM_TEST_BLOCK"
STRIDE = 1000
"""Blocks are first seeds that are multiples of this; a test uses fewer seeds than this."""

MAX_BLOCKS = 10
"""No test loops over more blocks than this."""


def rotation() -> int | None:
    """``LIM_TEST_BLOCK`` as a first seed, or None when it is unset or empty.

    Raises
    ------
    ValueError
        It is not a whole number >= 0 that is a multiple of :data:`STRIDE`.
    """
    raw = os.environ.get(ENV, "").strip()
    if not raw:
        return None
    try:
        k = int(raw)
    except ValueError:
        k = -1
    if k < 0 or k % STRIDE:
        raise ValueError(f"{ENV}={raw!r}: give a first seed, a whole multiple of {STRIDE} "
                         f"(e.g. {ENV}=100000)")
    return k


def block(default: int) -> int:
    """The first seed of a test that runs on one block: ``default``, or ``LIM_TEST_BLOCK``."""
    if default < 0 or default % STRIDE:
        raise ValueError(f"block {default}: not a multiple of {STRIDE}")
    k = rotation()
    return default if k is None else k


def blocks(*defaults: int) -> tuple[int, ...]:
    """The first seeds of a test that loops over several disjoint blocks: ``defaults``, or
    ``K, K + STRIDE, ...`` (as many) with ``LIM_TEST_BLOCK=K``."""
    if not 1 <= len(defaults) <= MAX_BLOCKS or len(set(defaults)) != len(defaults):
        raise ValueError(f"blocks {defaults}: give 1 to {MAX_BLOCKS} distinct blocks")
    for d in defaults:
        block(d)
    k = rotation()
    return defaults if k is None else tuple(k + i * STRIDE for i in range(len(defaults)))
