"""The model checks as a rich table: what ``identify``, ``validate`` and ``batch`` print."""

from __future__ import annotations

from lim.core.cli.common import shown


def _pct(v) -> str:
    return "-" if v is None else f"{v:.1f}"


def render_checks(console, checks: dict, title: str) -> None:
    """Fits from rest and k steps ahead (pooled / worst trial), the poles, the held steps,
    and, labelled, the fit with the initial state estimated; warnings in yellow."""
    from rich.table import Table

    outputs = list(checks["from_rest"]["pooled"])
    t = Table(title=f"{shown(title)} ({checks['trials']} trials)")
    t.add_column("check")
    for o in outputs:
        t.add_column(f"{shown(o)} [%]", justify="right")

    def row(label, part):
        ids = part.get("worst_trial") or {}
        t.add_row(label, *(f"{_pct(part['pooled'].get(o))} / {_pct(part['worst'].get(o))}"
                           + (f" (#{ids[o]})" if ids.get(o) is not None else "")
                           if part['pooled'].get(o) is not None else "not excited"
                           for o in outputs))

    row("from rest (pooled / worst, trial)", checks["from_rest"])
    for h, part in checks.get("kstep", {}).items():
        row(f"{h} s ahead", part)
    row("compare, x0 estimated", checks["compare_x0_estimated"])
    console.print(t)
    p = checks["poles"]
    state = ("[red]UNSTABLE[/]" if p["unstable"] else "[green]stable[/]")
    console.print(f"poles: {state}; {p['integrators']} integrators (exactly 1), largest other "
                  f"pole {p['max_non_integrator']:.4f}, spectral radius "
                  f"{p['spectral_radius']:.4f}")
    for ch, st in (checks.get("steps") or {}).items():
        errs = "; ".join(f"{shown(o)} " + ", ".join(f"{t_}s {_pct(v)} %" for t_, v in per.items())
                         for o, per in st["max_abs_error_pct"].items())
        console.print(f"held steps of {shown(ch)} +-{st['amplitude']:g} vs the plant: {errs}")
    both = checks.get("combined_steps") or {}
    if both.get("max_abs_error_pct"):
        errs = "; ".join(f"{shown(o)} " + ", ".join(f"{t_}s {_pct(v)} %" for t_, v in per.items())
                         for o, per in both["max_abs_error_pct"].items())
        console.print(f"combined held steps ({len(both['steps'])}, every input at once) vs "
                      f"the plant: {errs}")
    for w in checks.get("warnings", []):
        console.print(f"[yellow]warning:[/] {shown(w)}")
