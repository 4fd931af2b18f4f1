"""lim.data's Store implements the ports lim.core types its ``store`` parameters with
(lim.core.base.ports): every repository a port names, every method with a signature that
accepts the port's calls, every attribute of the records read back."""

from __future__ import annotations

import dataclasses
import inspect
import typing

import pytest

from lim.core.base import ports
from lim.data import AddResult, DecisionEvent, Store, StoredTrial

STORE_PORTS = (ports.PlantStore, ports.SweepStore, ports.WorkflowStore, ports.ReportStore)
RECORDS = {ports.StoredTrialRecord: StoredTrial, ports.DecisionEventRecord: DecisionEvent,
           ports.AddedTrials: AddResult}


def _members(proto) -> dict[str, object]:
    """The members a Protocol declares, its Protocol bases' included."""
    out: dict[str, object] = {}
    for base in reversed(proto.__mro__):
        if base is typing.Protocol or base is typing.Generic or base is object:
            continue
        out.update({k: v for k, v in vars(base).items()
                    if not k.startswith("_") and (callable(v) or isinstance(v, property))})
    return out


def _accepts(impl, port_method) -> list[str]:
    """Why ``impl`` cannot be called as ``port_method`` is (empty: it can): the port's
    positional parameters in the same places under the same names, its keyword-only ones by
    name, a default wherever the port has one, no other parameter without a default."""
    want = list(inspect.signature(port_method).parameters.values())[1:]  # without self
    have = list(inspect.signature(impl).parameters.values())
    by_name = {q.name: q for q in have}
    problems = []
    for i, p in enumerate(want):
        if p.kind is p.KEYWORD_ONLY:
            q = by_name.get(p.name)
            ok = q is not None and q.kind in (q.KEYWORD_ONLY, q.POSITIONAL_OR_KEYWORD)
        else:
            q = have[i] if i < len(have) else None
            ok = q is not None and q.name == p.name and q.kind is p.kind
        if not ok:
            problems.append(f"{p.name!r}: the implementation has {q or 'nothing'} there")
        elif p.default is not p.empty and q.default is q.empty:
            problems.append(f"{p.name!r}: the port gives a default, the implementation none")
    problems += [f"{q.name!r}: not in the port and without a default" for q in have
                 if q.name not in {p.name for p in want} and q.default is q.empty
                 and q.kind not in (q.VAR_POSITIONAL, q.VAR_KEYWORD)]
    return problems


@pytest.fixture(scope="module")
def store(tmp_path_factory):
    with Store.open(tmp_path_factory.mktemp("ports") / "lim.db") as s:
        yield s


@pytest.mark.parametrize("port", STORE_PORTS, ids=lambda p: p.__name__)
def test_the_store_has_every_repository_of_each_port_with_its_methods(store, port):
    problems = []
    for name, member in _members(port).items():
        if not hasattr(store, name):
            problems.append(f"Store has no {name!r}")
            continue
        repo_port = typing.get_type_hints(member.fget)["return"]
        if repo_port is str:  # the database's path
            assert isinstance(getattr(store, name), str)
            continue
        repo = getattr(store, name)
        for method_name, method in _members(repo_port).items():
            impl = getattr(repo, method_name, None)
            if not callable(impl):
                problems.append(f"store.{name}.{method_name}: missing")
                continue
            problems += [f"store.{name}.{method_name}: {p}" for p in _accepts(impl, method)]
    assert not problems, f"{port.__name__}: " + "; ".join(problems)


@pytest.mark.parametrize("port, record", RECORDS.items(), ids=lambda p: p.__name__)
def test_the_records_read_back_have_every_attribute_the_ports_read(port, record):
    have = {f.name for f in dataclasses.fields(record)} | {
        k for k, v in vars(record).items() if isinstance(v, property)}
    assert set(_members(port)) <= have, set(_members(port)) - have


def test_a_signature_the_store_does_not_accept_is_found(store):
    class Port(typing.Protocol):
        def list(self, channel: str | None = None, *, where=None) -> list: ...

        def colours(self, channel: str | None = None, *, colour: str) -> list: ...

    assert not _accepts(store.trials.list, Port.list)
    assert _accepts(store.trials.list, Port.colours)  # no keyword "colour"
    assert _accepts(lambda channel: None, Port.list)  # no default where the port has one
    assert _accepts(lambda passed, channel=None: None, Port.list)  # another name first
    # a required parameter the port never gives
    assert _accepts(lambda channel=None, *, where=None, limit: None, Port.list)
