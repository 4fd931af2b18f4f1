"""How ``lim-core`` names the input an error is about: the library's ``param`` as each
command's flag, and the one-line error message built from the error's attributes.

An error names its input one of these ways (:func:`where`):

- ``FILE[:LINE[:COLUMN]]`` (its ``source``), then the key or column within the file;
- the command's flag or positional argument for ``param`` (:data:`FLAGS`);
- a config key (dotted, ``campaign.seeds``) as itself;
- nothing, when ``param`` is None: the message says what is wrong.

A ``param`` of none of these is rendered as itself; ``tests/test_bad_input_corpus.py``
checks that every param the corpus raises has a flag or one of the renderings above.
"""

from __future__ import annotations

import sys

from lim.core.base.errors import BadInput, Hint

PLANT_FLAGS = {"plant": "--plant", "operating_point": "--operating-point", "bands": "--band",
               "parameters": "--set"}
"""The plant options every command with ``--plant`` takes (:func:`common.common_parents`)."""

COMMON = {**PLANT_FLAGS, "db": "--db", "overwrite": "--force", "channel": "--channel",
          "path": "-o", "criteria": "--criteria", "dt_s": "--dt", "duration_s": "--duration"}
"""Parameters every command names alike (where it has the option)."""

_GRID = {"std": "--std", "stds": "--std", "period_s": "--period", "periods_s": "--period",
         "seeds": "--seeds", "first_seed": "--first-seed", "kind": "--signal"}
_SWEEP = {"workers": "--workers", "batch_size": "--batch-size", "scheduler": "--scheduler",
          "worker_timeout_s": "--worker-timeout"}
_IDENT = {"method": "--method", "order": "--order", "ts_s": "--ts", "horizon": "--horizon",
          "subspace_method": "--subspace-method", "order_rule": "--order-rule",
          "holdout_every": "--holdout-every", "not_excited": "--not-excited",
          "input_map": "--input-map", "horizons_s": "--horizons", "x0": "--x0",
          "drift": "--drift", "highpass_s": "--highpass", "refine": "--refine"}
_FILTER = {"filter": "--filter", "where": "--filter"}

FLAGS: dict[str, dict[str, str]] = {
    "plant": {},
    "dynamics": {"stds": "--std", "step": "--step"},
    "design": {**_GRID, "model_trials": "--model-trials", "order": "--order",
               "environment": "--environment", "top": "--top"},
    "simulate": {**_GRID, "seed": "--seed", "out": "--out"},
    "sweep": {**_GRID, **_SWEEP, "strict": "--strict"},
    "trials": {**_FILTER, "trial_id": "ID", "search": "--search", "decision": "--decision",
               "history": "--history", "campaign_id": "--campaign"},
    "decide": {**_FILTER, "tokens": "ID", "selection": "ID", "trial_id": "ID",
               "verdict": "VERDICT", "reviewer": "--reviewer", "text": "--comment",
               "comment": "--comment",
               "event_id": "--event", "group_id": "--group", "dry_run": "--dry-run",
               "role": "--role"},
    "agreement": {"reviewers_required": "--require", "campaign_id": "--campaign",
                  "top": "--top"},
    "rescreen": {**_FILTER, "path": "--criteria", "description": "--description",
                 "batch_size": "--batch-size"},
    "import": {"heading_tolerance_deg": "--heading-tolerance", "u0_mps": "--u0",
               "speed_tolerance": "--speed-tolerance", "u0_window_s": "--u0-window",
               "run_in_s": "--run-in", "position_noise_m": "--position-noise",
               "deviations": "--deviations"},
    "plan": {"fmt": "--format", "envelope_fraction": "--envelope",
             "campaign_id": "--campaign", "run_in_s": "--run-in"},
    "identify": {**_IDENT, "any_decision": "--any-decision"},
    "merge": {"reduce_tol": "--reduce", "coupled": "--coupled",
              "coupled_trial_ids": "--coupled-trials"},
    "validate": {"model_id": "MODEL_ID", "horizons_s": "--horizons"},
    "export": {"model_id": "MODEL_ID", "fmt": "--format"},
    "batch": {"workers": "--workers", "strict": "--strict",
              "operating_points": "--operating-points"},
    "mpc": {"model_id": "MODEL_ID", "models": "--models", "model": "--models",
            "scenario": "--scenario",
            "duration_s": "--duration"},
    "selection": {"holdout_every": "--holdout-every", "blocks": "--blocks",
                  "environments": "--env", "independent_seeds": "--independent-seeds",
                  "methods": "--methods"},
    "report": {"examples_per_channel": "--examples", "mpc_duration_s": "--mpc-duration",
               "pdf_path": "--pdf"},
    "check": {},
    "backup": {},
}
"""Command -> library parameter -> its flag (or positional argument) in that command;
:data:`COMMON` applies where a command does not say otherwise."""

def flag(command: str, param: str) -> str | None:
    """The flag (or positional) of ``param`` in ``command``, None when it has none."""
    return FLAGS.get(command, {}).get(param) or COMMON.get(param)


def where(command: str, exc: BadInput) -> str | None:
    """How the error line names the input (see the module docstring); None: not at all."""
    key = exc.param
    if exc.source is not None:
        return f"{exc.source}: {key}" if key else str(exc.source)
    if key is None:
        return None
    return flag(command, key) or key


def deliberate(command: str, exc: BadInput) -> bool:
    """Whether :func:`where` names ``exc`` by a rule rather than the last resort (its param
    as itself): the test of the flag tables."""
    key = exc.param
    return (exc.source is not None or key is None or "." in key
            or flag(command, key) is not None)


def hint_text(command: str, hint: Hint) -> str:
    """``use --force to replace it``: the hint with the command's flag for its param."""
    name = flag(command, hint.param) or hint.param
    value = "" if hint.value is True or hint.value is None else f" {hint.value}"
    return f"use {name}{value} {hint.does}"


def message(command: str, exc: BaseException) -> str:
    """The text after ``lim-core COMMAND: error: `` for an error of the library or the CLI."""
    if not isinstance(exc, BadInput):
        text = str(exc)
    else:
        named = where(command, exc)
        text = f"{named}: {exc.message}" if named else exc.message
        if exc.hint is not None:
            text += f"; {hint_text(command, exc.hint)}"
    advice = check_advice(exc)
    return f"{text}; {advice}" if advice else text


def check_advice(exc: BaseException) -> str | None:
    """The CLI's advice on a damaged database: the command that lists what is damaged."""
    errors = sys.modules.get("lim.data.errors")  # not loaded: not one of the store's errors
    if errors is None:
        return None
    if isinstance(exc, errors.CorruptDatabase):
        return f"see what is affected with: lim-core check --full --db {exc.source}"
    if isinstance(exc, errors.DamagedRecord):
        return "lim-core check --full lists every damaged record"
    return None
