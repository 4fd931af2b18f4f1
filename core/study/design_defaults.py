"""The design's defaults, light enough for ``lim-core design --help`` to show them."""

MIN_MODEL_TRIALS = 2
"""Accepted trials a cell needs before a model is identified from it."""

MODEL_TRIALS = 10
"""Accepted trials a cell's model is identified from (its first, in seed order): the same
number for every cell, so the fit measures what a cell's trials teach, not how many of them
were accepted (the acceptance counts that, once). With 5 the fits of the ship's n cells in
Table 1's box spread over 56-95 % on one seed block; 10 cost no more time (the
identification's cost hardly grows with its data)."""

DESIGN_SEEDS = 200
"""Default seeds per cell: the acceptance's 95 % interval is about +-6 points at 20 %."""
