"""The footer of every lim-tui screen: Help and Quit first, so no width hides them.

Textual's footer lists the focused widget's keys, then the screen's, then the app's, and
cuts what does not fit at the right: at 80 columns the trials screen lost ``? Help`` and
``q Quit``. This footer lists the app's keys (help, quit) first, and turns compact (less
padding, no ``^p palette`` key drawn over the others) below :data:`COMPACT_BELOW` columns.
Its keys are :class:`LimFooterKey`, drawn as Textual's footer draws its own.
"""

from __future__ import annotations

from rich.text import Text
from textual.app import ComposeResult
from textual.events import Resize
from textual.reactive import reactive
from textual.widget import Widget
from textual.widgets import Footer

COMPACT_BELOW = 100
"""Terminal width [columns] under which the footer drops its padding."""


class LimFooterKey(Widget):
    """One key of the footer: the key, then what it does; a click presses it."""

    ALLOW_SELECT = False
    COMPONENT_CLASSES = {"footer-key--key", "footer-key--description"}

    DEFAULT_CSS = """
    LimFooterKey {
        width: auto;
        height: 1;
        text-wrap: nowrap;
        background: $footer-item-background;
        .footer-key--key {
            color: $footer-key-foreground;
            background: $footer-key-background;
            text-style: bold;
            padding: 0 1;
        }

        .footer-key--description {
            padding: 0 1 0 0;
            color: $footer-description-foreground;
            background: $footer-description-background;
        }

        &:hover {
            pointer: pointer;
            color: $footer-key-foreground;
            background: $block-hover-background;
        }

        &.-disabled {
            text-style: dim;
        }

        &.-compact {
            .footer-key--key {
                padding: 0;
            }
            .footer-key--description {
                padding: 0 0 0 1;
            }
        }
    }
    """

    compact = reactive(True)
    """Drawn compact (no padding)."""

    def __init__(self, key: str, key_display: str, description: str, action: str,
                 disabled: bool = False, tooltip: str = "", classes: str = "") -> None:
        self.key = key
        self.key_display = key_display
        self.description = description
        self.action = action
        self.key_disabled = disabled
        """The key does nothing here now (drawn dim; a click rings the bell)."""
        if disabled:
            classes += " -disabled"
        super().__init__(classes=classes)
        self.set_reactive(Widget.shrink, False)
        if tooltip:
            self.tooltip = tooltip

    def render(self) -> Text:
        key_style = self.get_component_rich_style("footer-key--key")
        description_style = self.get_component_rich_style("footer-key--description")
        key_padding = self.get_component_styles("footer-key--key").padding
        description_padding = self.get_component_styles("footer-key--description").padding
        if self.description:
            text = Text.assemble(
                (" " * key_padding.left + self.key_display + " " * key_padding.right,
                 key_style),
                (" " * description_padding.left + self.description
                 + " " * description_padding.right, description_style))
        else:
            text = Text.assemble((self.key_display, key_style))
        text.stylize_before(self.rich_style)
        return text

    def on_mouse_down(self) -> None:
        if self.key_disabled:
            self.app.bell()
        else:
            self.app.simulate_key(self.key)

    def watch_compact(self, compact: bool) -> None:
        self.set_class(compact, "-compact")


class LimFooter(Footer):
    """A :class:`textual.widgets.Footer` with the app's keys first (see the module)."""

    DEFAULT_CSS = """
    LimFooter.-compact LimFooterKey {
        margin-right: 1;
    }

    LimFooter LimFooterKey.-command-palette {
        dock: right;
        padding-right: 1;
        border-left: vkey $foreground 20%;
    }

    LimFooter.-compact LimFooterKey.-command-palette {
        padding-right: 0;
    }
    """

    keys_ready = False
    """Whether the screen's keys are known (its first bindings signal came)."""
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
        if not self.keys_ready:
            return
        entries = self._entries()
        self._shown = (tuple(entries), self.compact)
        self.styles.grid_size_columns = sum(1 for e in entries if not e[6])
        for key, display, description, action, enabled, tooltip, classes in entries:
            item = LimFooterKey(key, display, description, action, disabled=not enabled,
                                tooltip=tooltip, classes=classes)
            if classes:  # the palette key keeps its own (compact) style
                yield item
                continue
            # born in the footer's style: a key starts compact and would restyle itself
            # twice on mount (compact, then not) — most of a screen switch's cost
            item.set_reactive(LimFooterKey.compact, self.compact)
            item.set_class(self.compact, "-compact", update=False)
            yield item.data_bind(compact=Footer.compact)

    def bindings_changed(self, screen) -> None:
        # Textual recomposes on every bindings signal (a focus change, a screen switch);
        # the footer is rebuilt only when the keys it shows changed
        self.keys_ready = True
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
