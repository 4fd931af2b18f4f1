"""What every lim-tui screen has: the app typed as lim's (and a dialog, its place).

A screen's ``self.app`` is Textual's :class:`~textual.app.App`; what lim adds to it (the open
store, the reviewer, the review session, the plant, decisions, navigation) a screen reads
through ``self.lim``, typed by :class:`LimApi`, the part of :class:`lim.tui.app.LimApp` the
screens use. The screens import this module, never the app's (which imports the screens),
so the import graph has no cycle; tests/test_tui_structure.py checks that LimApp implements
every member of LimApi.
"""

from __future__ import annotations

from pathlib import Path
from typing import Protocol, TypeVar, cast

from textual.screen import ModalScreen, Screen

from lim.core.plant import Plant
from lim.core.plant.info import PlantInfo
from lim.data.store import Store
from lim.tui.review_session import ReviewSession

ResultT = TypeVar("ResultT")


class LimApi(Protocol):
    """The app as the screens use it beyond Textual's App (implemented by LimApp)."""

    db_path: Path
    reviewer: str
    """The name recorded with every decision."""
    store: Store | None
    """The open store (``None`` only before it is opened: no lim screen is shown then, the
    error screen aside)."""
    session: ReviewSession | None
    """The trials table's set and the review's walk (opened with the store)."""
    plant_ref: str | None
    """How worker processes load :attr:`plant` (``None``: the built-in plant)."""
    dynamics_cache: dict
    """channel -> lim.core.study.dynamics.DynamicsResult, computed once per session."""

    @property
    def plant(self) -> Plant: ...

    @property
    def plant_info(self) -> PlantInfo: ...

    def trial_plant(self, trial) -> PlantInfo: ...

    def decide(self, trial_id: int, verdict: str, comment: str | None = None) -> bool: ...

    def comment(self, trial_id: int, text: str) -> bool: ...

    def action_goto(self, mode: str) -> None: ...

    def show_trials(self, **filters) -> None: ...

    def open_review(self, trial_id: int, ids: list[int] | None = None) -> None: ...

    def last_reviewed_id(self) -> int | None: ...

    def leave_field(self) -> bool: ...


class LimScreen(Screen[ResultT]):
    """A screen of lim-tui."""

    @property
    def lim(self) -> LimApi:
        """The app, typed as lim's (every lim screen runs in LimApp)."""
        return cast(LimApi, self.app)


class LimModal(ModalScreen[ResultT]):
    """A dialog of lim-tui: centred over the screen it was opened on."""

    DEFAULT_CSS = """
    LimModal {
        align: center middle;
        background: $background 60%;
    }
    """

    @property
    def lim(self) -> LimApi:
        """The app, typed as lim's (every lim dialog runs in LimApp)."""
        return cast(LimApi, self.app)
