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

    def compose(self) -> ComposeResult:
        if not self._bindings_ready:
            return
        active = list(self.screen.active_bindings.values())
        # stable sort: the app's own keys first, help before quit (q, or ctrl+q in a text
        # field), then the screen's in their order
        active.sort(key=lambda ab: (ab.node is not self.app, ab.binding.action != "help"))
        by_action: dict[str, tuple] = {}
        for _node, binding, enabled, tooltip in active:
            if binding.show and binding.key != self.app.COMMAND_PALETTE_BINDING:
                by_action.setdefault(binding.action, (binding, enabled, tooltip))
        self.styles.grid_size_columns = len(by_action)
        for binding, enabled, tooltip in by_action.values():
            yield FooterKey(binding.key, self.app.get_key_display(binding),
                            binding.description, binding.action, disabled=not enabled,
                            tooltip=tooltip).data_bind(compact=Footer.compact)
        if self.show_command_palette and self.app.ENABLE_COMMAND_PALETTE:
            palette = self.screen.active_bindings.get(self.app.COMMAND_PALETTE_BINDING)
            if palette is not None:
                _node, binding, enabled, tooltip = palette
                yield FooterKey(binding.key, self.app.get_key_display(binding),
                                binding.description, binding.action,
                                classes="-command-palette", disabled=not enabled,
                                tooltip=binding.tooltip or binding.description)

    def on_resize(self, event: Resize) -> None:
        narrow = self.app.size.width < COMPACT_BELOW
        self.compact = narrow
        # ^p palette is docked over the last keys when narrow (ctrl+p still works; help lists it)
        self.show_command_palette = not narrow
