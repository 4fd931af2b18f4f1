"""The footer of every lim-tui screen: Help and Quit first, so no width hides them.

Textual's footer lists the focused widget's keys, then the screen's, then the app's, and
cuts what does not fit at the right: at 80 columns the trials screen lost ``? Help`` and
``q Quit``. This footer lists the app's keys (help, quit) first, and turns compact (less
padding, no ``^p palette`` key drawn over the others) below :data:`COMPACT_BELOW` columns.
"""

from __future__ import annotations

from textual.app import ComposeResult
from textual.events import Resize
from textual.widgets import Footer
from textual.widgets._footer import FooterKey

COMPACT_BELOW = 100
"""Terminal width [columns] under which the footer drops its padding."""


class LimFooter(Footer):
    """A :class:`textual.widgets.Footer` with the app's keys first (see the module)."""

    _shown: tuple | None = None
    """What the footer last composed (see :meth:`bindings_changed`)."""

    def _entries(self) -> list[tuple]:
        """(key, display, description, action, enabled, tooltip, classes) of each key shown."""
        active = list(self.screen.active_bindings.values())
        # stable sort: the app's own keys first, help before quit (q, or ctrl+q in a text
        # field), then the screen's in their order
        active.sort(key=lambda ab: (ab.node is not self.app, ab.binding.action != "help"))
        by_action: dict[str, tuple] = {}
        for _node, binding, enabled, tooltip in active:
            if binding.show and binding.key != self.app.COMMAND_PALETTE_BINDING:
                by_action.setdefault(binding.action, (
                    binding.key, self.app.get_key_display(binding), binding.description,
                    binding.action, enabled, tooltip, ""))
        entries = list(by_action.values())
        if self.show_command_palette and self.app.ENABLE_COMMAND_PALETTE:
            palette = self.screen.active_bindings.get(self.app.COMMAND_PALETTE_BINDING)
            if palette is not None:
                _node, binding, enabled, _tooltip = palette
                entries.append((binding.key, self.app.get_key_display(binding),
                                binding.description, binding.action, enabled,
                                binding.tooltip or binding.description, "-command-palette"))
        return entries

    def compose(self) -> ComposeResult:
        if not self._bindings_ready:
            return
        entries = self._entries()
        self._shown = (tuple(entries), self.compact)
        self.styles.grid_size_columns = sum(1 for e in entries if not e[6])
        for key, display, description, action, enabled, tooltip, classes in entries:
            item = FooterKey(key, display, description, action, disabled=not enabled,
                             tooltip=tooltip, classes=classes)
            if classes:  # the palette key keeps Textual's own (compact) style
                yield item
                continue
            # born in the footer's style: FooterKey starts compact and would restyle
            # itself twice on mount (compact, then not) — most of a screen switch's cost
            item.set_reactive(FooterKey.compact, self.compact)
            item.set_class(self.compact, "-compact", update=False)
            yield item.data_bind(compact=Footer.compact)

    def bindings_changed(self, screen) -> None:
        # Textual recomposes on every bindings signal (a focus change, a screen switch);
        # the footer is rebuilt only when the keys it shows changed
        self._bindings_ready = True
        if not screen.app.app_focus:
            return
        if self.is_attached and screen is self.screen:
            self.call_after_refresh(self._recompose_if_changed)

    async def _recompose_if_changed(self) -> None:
        if self.is_attached and self._shown != (tuple(self._entries()), self.compact):
            await self.recompose()

    def on_resize(self, event: Resize) -> None:
        narrow = self.app.size.width < COMPACT_BELOW
        if narrow != self.compact:  # the palette key comes or goes: the keys are rebuilt
            self.call_after_refresh(self._recompose_if_changed)
        self.compact = narrow
        # ^p palette is docked over the last keys when narrow (ctrl+p still works; help lists it)
        self.show_command_palette = not narrow
