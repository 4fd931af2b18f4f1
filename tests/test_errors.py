"""Errors as data: a BadInput says which input is wrong in its attributes, and each front end
names that input its own way (the library by its parameter, lim-core by its flag, the
screens by their field)."""

from __future__ import annotations

import pickle
import tomllib

import pytest

from lim.core.base.errors import BadInput, Hint, LimError, Source, not_toml
from lim.core.cli import flags
from lim.tui.wording import field_message


def test_bad_input_is_a_value_error_of_the_lim_family_with_its_input_as_data():
    exc = BadInput("must be > 0, got -1", param="period_s", value=-1)
    assert isinstance(exc, ValueError) and isinstance(exc, LimError)
    assert (exc.message, exc.param, exc.value, exc.source, exc.hint) == (
        "must be > 0, got -1", "period_s", -1, None, None)
    assert str(exc) == "period_s: must be > 0, got -1"


def test_the_library_form_names_the_file_position_the_key_and_the_hint():
    cell = BadInput("not a finite number: 'abc'", param="x", source=Source("t.csv", 7, 5))
    assert str(cell) == "t.csv:7:5: x: not a finite number: 'abc'"
    assert str(BadInput("no such file", source=Source("c.toml"))) == "c.toml: no such file"
    exists = BadInput("'m.json' exists", param="path", hint=Hint("overwrite", "to replace it"))
    assert str(exists) == "path: 'm.json' exists; use overwrite=True to replace it"
    assert str(BadInput("the message alone")) == "the message alone"


def test_a_wrapper_changes_attributes_and_keeps_the_class():
    from lim.data.errors import UnknownId

    exc = UnknownId("no such model 9 in x.db", param="model_id", value=9)
    moved = exc.replace(param="models")
    assert type(moved) is UnknownId and (moved.param, moved.value) == ("models", 9)


def test_an_error_keeps_its_attributes_across_processes():
    """Sweeps run in worker processes: their errors come back pickled."""
    exc = BadInput("bad", param="seeds", value=0, source=Source("c.toml", 2),
                   hint=Hint("seeds", "to run one", 1))
    back = pickle.loads(pickle.dumps(exc))
    assert (str(back), back.param, back.value, back.source, back.hint) == (
        str(exc), "seeds", 0, Source("c.toml", 2), Hint("seeds", "to run one", 1))



def toml_error(text: str) -> tomllib.TOMLDecodeError:
    try:
        tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        return exc
    raise AssertionError(f"{text!r} parsed")


def test_a_toml_syntax_error_is_at_its_line_and_column():
    exc = not_toml(toml_error("[n.dx]\nmax_abs = = 1\n"), "c.toml")
    assert (exc.source, exc.param) == (Source("c.toml", 2, 11), None)
    assert str(exc) == "c.toml:2:11: not valid TOML: Invalid value"
    # at the end of the document there is no position: the file alone
    assert not_toml(toml_error('x = "'), "c.toml").source == Source("c.toml")


def test_a_toml_error_that_carries_its_position_is_read_from_it():
    """Python 3.14's tomllib gives msg, lineno and colno as attributes."""
    exc = toml_error("[n\n")
    exc.msg, exc.lineno, exc.colno = "Expected ']'", 1, 3
    assert str(not_toml(exc, "c.toml")) == "c.toml:1:3: not valid TOML: Expected ']'"


@pytest.mark.parametrize("exc, line", [
    (BadInput("must be > 0, got -1", param="period_s"), "--period: must be > 0, got -1"),
    (BadInput("no such model 9 in x.db", param="model_id"), "MODEL_ID: no such model 9 in x.db"),
    (BadInput("must be >= 1, got 0", param="campaign.seeds"),
     "campaign.seeds: must be >= 1, got 0"),
    (BadInput("unknown key", param="n.foo", source=Source("c.toml")), "c.toml: n.foo: unknown key"),
    (BadInput("'m.json' exists", param="path", hint=Hint("overwrite", "to replace it")),
     "-o: 'm.json' exists; use --force to replace it"),
    (BadInput("a run-in too long", param="t", source=Source("x.csv", 2, 2),
              hint=Hint("run_in_s", "to shorten it", None)),
     "x.csv:2:2: t: a run-in too long; use --run-in to shorten it"),
    (BadInput("trial 2: no standing decision to undo"), "trial 2: no standing decision to undo"),
    (LimError("scheduler: a Dask cluster needs lim's [cluster] extra"),
     "scheduler: a Dask cluster needs lim's [cluster] extra"),
])
def test_lim_core_names_the_input_by_the_commands_flag(exc, line):
    command = {"period_s": "simulate", "path": "export", "model_id": "validate",
               "t": "import"}.get(getattr(exc, "param", None), "batch")
    assert flags.message(command, exc) == line


def test_a_hint_names_its_value_unless_it_is_a_switch():
    exc = BadInput("not yours", hint=Hint("event_id", "to take it back", 1))
    assert flags.message("decide", exc) == "not yours; use --event 1 to take it back"


def test_one_param_is_each_commands_own_flag():
    assert flags.flag("rescreen", "path") == "--criteria"
    assert flags.flag("plan", "path") == "-o"
    assert flags.flag("mpc", "duration_s") == flags.flag("simulate", "duration_s") == "--duration"
    assert flags.flag("identify", "no_such_param") is None


def test_a_damaged_database_gets_the_command_that_lists_the_damage():
    from lim.data.errors import CorruptDatabase, DamagedRecord

    corrupt = CorruptDatabase("the database is damaged (malformed)", source=Source("a.db"))
    assert flags.message("trials", corrupt) == (
        "a.db: the database is damaged (malformed); see what is affected with: "
        "lim-core check --full --db a.db")
    damaged = DamagedRecord("a.db: trial 3: its stored record cannot be decoded")
    assert flags.message("trials", damaged).endswith(
        "; lim-core check --full lists every damaged record")


def test_the_screens_name_the_input_by_their_field_and_ask_instead_of_hinting():
    exists = BadInput("'m.json' exists", param="path", hint=Hint("overwrite", "to replace it"))
    assert field_message(exists) == "file: 'm.json' exists"
    assert field_message(BadInput("got 0", param="seeds")) == "seeds: got 0"
    assert field_message(BadInput("got 0", param="seeds"), {"seeds": "seeds per cell"}) == (
        "seeds per cell: got 0")
    # a parameter no field gives: the message alone; a file's contents: its position
    assert field_message(BadInput("must be >= 2", param="horizon")) == "must be >= 2"
    cell = BadInput("not a finite number", param="x", source=Source("t.csv", 7, 5))
    assert field_message(cell) == "t.csv:7:5: x: not a finite number"


def test_the_screens_show_any_other_error_or_text_as_it_is_but_clean():
    assert field_message(LimError("channel n excites no output")) == (
        "channel n excites no output")
    assert field_message("order: at least 1, got 0\x1b[2J") == "order: at least 1, got 0"
    assert field_message(BadInput("bad\x1b]52;c;eA==\x07 name", param="path")) == (
        "file: bad name")
