"""What the model board and the comparison both do to models: merge the marked ones, open a
model's plots."""

from __future__ import annotations

from lim.tui.markup import escape
from lim.tui.services import merge_ids, merge_parts


def start_merge(screen, summaries: list[dict]) -> None:
    """Merge the channel models ``summaries`` in ``screen``'s ``merge`` worker (the board's
    or the comparison's), or say why they cannot be merged."""
    ids, why = merge_ids(summaries)
    if ids is None:
        screen.notify(escape(why), severity="warning", timeout=6)
        return
    screen.notify(f"merging {escape(merge_parts(ids))} and validating the MIMO LIM…", timeout=4)
    screen.merge(ids)


def open_plots(app, model_id: int) -> None:
    """Push the step/Bode/pole screen of ``model_id`` when this build has it."""
    try:
        # a build may ship without the plots screen: said, not a traceback
        # lazy: the plots screen and its tabs; the board and the comparison open without
        from lim.tui.screens.model_plots_screen import ModelPlotsScreen
    except ImportError:
        app.notify("step, Bode and pole plots: not available in this build",
                   severity="warning", timeout=5)
        return
    app.push_screen(ModelPlotsScreen(model_id))
