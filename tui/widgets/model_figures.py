"""How a model's checks read on screen: its name, the weakest output's fit, its poles.

Shared by the model board, the comparison and the model-against-data screens, so one model
reads the same everywhere (an unstable one is flagged the same way on each).
"""

from __future__ import annotations

import math

from rich.text import Text

from lim.core.base.usertext import clean


def model_name(summary: dict) -> str:
    """``n``, ``delta``, ``MIMO`` or ``MIMO coupled`` (a merge refined on combined trials)."""
    if summary.get("kind") == "simo":
        return clean(summary.get("channel") or "?")
    return "MIMO coupled" if summary.get("coupled") else "MIMO"


def off_point_mark(summary: dict, plant_inputs: dict, plant_speed_mps: float,
                   share: float) -> Text:
    """A mark for a model identified at another operating point than the plant's: ``" @n 6.5"``
    (the inputs that differ), bold when its speed differs from the plant's by more than
    ``share`` of it (used there, the model is off its point); empty for a model of the
    plant's own point or one that does not say."""
    point = summary.get("operating_point") or {}
    moved = {k: v for k, v in point.items() if k in plant_inputs
             and isinstance(v, int | float) and abs(v - plant_inputs[k]) > 1e-9}
    if not moved:
        return Text("")
    speed = point.get("u_mps")
    off = isinstance(speed, int | float) and abs(speed - plant_speed_mps) > share * abs(
        plant_speed_mps)
    label = " ".join(f"{clean(k)} {v:g}" for k, v in moved.items())
    return Text(f" @{label}", style="bold yellow" if off else "yellow")


def weakest(fits: dict | None) -> float | None:
    """The lowest fit [%] over the outputs that have one (not-excited outputs are ``None``)."""
    values = [v for v in (fits or {}).values()
              if isinstance(v, int | float) and math.isfinite(v)]
    return min(values) if values else None


def fit_cell(value: float | None) -> Text:
    """A fit [%] coloured by quality (green >= 80, yellow >= 50, red below); ``-`` when none."""
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return Text("-", style="dim", justify="right")
    style = "green" if value >= 80 else ("yellow" if value >= 50 else "red")
    text = f"{value:.1f}" if value > -1000 else f"{value:.0f}"  # keeps columns narrow
    return Text(text, style=style, justify="right")


def number_cell(value: float | None, fmt: str = "{:.4f}", style: str = "") -> Text:
    if value is None:
        return Text("-", style="dim", justify="right")
    return Text(fmt.format(value), style=style, justify="right")


def radius_text(summary: dict) -> str:
    """The spectral radius, with the digits that show a growing mode just above 1."""
    value = summary.get("spectral_radius")
    if value is None:
        return "-"
    return f"{value:.6f}" if summary.get("stable") is False else f"{value:.4f}"


def radius_cell(summary: dict) -> Text:
    if summary.get("spectral_radius") is None:
        return Text("-", style="dim", justify="right")
    return Text(radius_text(summary), justify="right",
                style="bold red" if summary.get("stable") is False else "")


def stability_cell(summary: dict) -> Text:
    """``stable``, ``UNSTABLE (k)`` in bold red, or ``not checked``."""
    stable = summary.get("stable")
    if stable is None:
        return Text("not checked", style="dim")
    if not stable:
        return Text(f"UNSTABLE ({summary.get('unstable')})", style="bold white on red")
    return Text("stable", style="green")


def unstable_banner(summary: dict) -> str:
    """Markup for a screen's model line: empty for a stable model."""
    if summary.get("stable") is False:
        return (f" [bold white on red] UNSTABLE: {summary.get('unstable')} growing pole(s), "
                f"spectral radius {radius_text(summary)} [/]")
    if summary.get("stable") is None:
        return " [dim](poles not checked)[/]"
    return ""


def horizons_of(summaries) -> list[str]:
    """The k-step horizons [s] any model's headline checks have, in numeric order."""
    found = {h for s in summaries for h in ((s.get("headline") or {}).get("kstep") or {})}
    return sorted(found, key=float) or ["10", "30", "60"]


def pooled(headline: dict | None, key: str, horizon: str | None = None) -> dict:
    """The pooled fits {output: %} of ``key`` ("from_rest", "kstep", "compare_x0_estimated")."""
    if not headline:
        return {}
    part = headline.get(key) or {}
    if horizon is not None:
        part = part.get(horizon) or {}
    return part.get("pooled") or {}
