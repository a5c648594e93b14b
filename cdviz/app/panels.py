"""GUI panels: each class owns one folder of widgets and exposes its handles.

Callbacks here only record what the user asked for and hand it to the app
(the ``on_*`` callables); the app changes the state, and the state's listeners
refresh the panels. Widget updates from the server carry ``event.client is
None`` and are ignored, so refreshing a panel never loops back into an edit.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import viser

from cdviz.world import MOTIONS, PlannerSettings

if TYPE_CHECKING:
    from cdviz.plan import Seed

OBJECTIVE_LABELS: dict[str, str] = {"mcd": "MCD", "mcr": "MCR", "shortest": "Shortest path"}
STEERING_LABELS: dict[Seed, str] = {
    "default": "Default",
    "off": "Paper's plain MPC",
    "mcr-exact": "Exact MCR route",
}
"""Steering dropdown labels by :func:`cdviz.plan.solve` ``seed``."""
STEERING_SEEDS = {label: seed for seed, label in STEERING_LABELS.items()}
"""Dropdown label of each objective."""
LABEL_OBJECTIVES = {label: key for key, label in OBJECTIVE_LABELS.items()}
NO_SELECTION = "(none)"


def _assign(handle: Any, value: Any) -> None:
    """Set a widget's value (viser's type hints make ``value`` read-only for mypy)."""
    handle.value = value


def _from_user(event: viser.GuiEvent) -> bool:
    return event.client is not None


class SolvePanel:
    """Objective, M_i, horizon, advanced weights, Solve, solve on edit, progress."""

    def __init__(
        self,
        server: viser.ViserServer,
        settings: PlannerSettings,
        on_settings: Callable[[dict[str, Any]], None],
        on_solve: Callable[[], object],
    ) -> None:
        gui = server.gui
        self._on_settings = on_settings
        with gui.add_folder("Solve"):
            self.objective = gui.add_dropdown(
                "Objective",
                tuple(OBJECTIVE_LABELS.values()),
                initial_value=OBJECTIVE_LABELS[settings.objective],
            )
            self.m_i = gui.add_slider(
                "M_i", min=0.0, max=5.0, step=0.05, initial_value=settings.M_i
            )
            self.horizon = gui.add_slider(
                "Horizon", min=2, max=100, step=1, initial_value=min(settings.horizon, 100)
            )
            with gui.add_folder("Advanced", expand_by_default=False):
                self.m_x = gui.add_number("M_x", initial_value=settings.M_x, min=0.0, step=0.05)
                self.m_u = gui.add_number("M_u", initial_value=settings.M_u, min=0.0, step=0.01)
                self.m_g = gui.add_number("M_g", initial_value=settings.M_g, min=0.0, step=0.5)
                self.dt = gui.add_number(
                    "dt", initial_value=settings.dt, min=0.01, max=1.0, step=0.01
                )
                self.steering = gui.add_dropdown(
                    "Steering",
                    tuple(STEERING_LABELS.values()),
                    initial_value=STEERING_LABELS["default"],
                    hint="How stage 1 is steered: MCR's weighted grid path (default), the "
                    "paper's plain MPC, or the exact grid MCR route.",
                )
            self.solve = gui.add_button("Solve", color="blue")
            self.solve_on_edit = gui.add_checkbox("Solve on edit", initial_value=False)
            self.progress = gui.add_progress_bar(0.0, animated=False)
            self.status = gui.add_markdown("Ready.")

        self.objective.on_update(self._changed("objective"))
        self.m_i.on_update(self._changed("M_i"))
        self.horizon.on_update(self._changed("horizon"))
        self.m_x.on_update(self._changed("M_x"))
        self.m_u.on_update(self._changed("M_u"))
        self.m_g.on_update(self._changed("M_g"))
        self.dt.on_update(self._changed("dt"))

        @self.solve.on_click
        def _(_event: viser.GuiEvent) -> None:
            on_solve()

    def _changed(self, name: str) -> Callable[[viser.GuiEvent], None]:
        def callback(event: viser.GuiEvent) -> None:
            if not _from_user(event):
                return
            value = event.target.value
            if name == "objective":
                value = LABEL_OBJECTIVES[value]
            elif name == "horizon":
                value = int(value)
            else:
                value = float(value)
            self._on_settings({name: value})

        return callback

    @property
    def seed(self) -> Seed:
        """The chosen steering as :func:`cdviz.plan.solve`'s ``seed``."""
        return STEERING_SEEDS[self.steering.value]

    def show_settings(self, settings: PlannerSettings) -> None:
        """Make the widgets show ``settings`` (after an import, undo or another tab)."""
        _assign(self.objective, OBJECTIVE_LABELS[settings.objective])
        _assign(self.m_i, settings.M_i)
        _assign(self.horizon, settings.horizon)
        _assign(self.m_x, settings.M_x)
        _assign(self.m_u, settings.M_u)
        _assign(self.m_g, settings.M_g)
        _assign(self.dt, settings.dt)

    def show_progress(self, percent: float, text: str | None = None) -> None:
        _assign(self.progress, min(100.0, max(0.0, percent)))
        if text is not None:
            self.status.content = text


class ResultsPanel:
    """The last plan's metrics, or why there is none."""

    def __init__(self, server: viser.ViserServer) -> None:
        with server.gui.add_folder("Results"):
            self.text = server.gui.add_markdown("No plan yet: press **Solve**.")

    def show(self, markdown: str) -> None:
        self.text.content = markdown


class PlaybackPanel:
    """Play / pause, speed and the timeline slider."""

    def __init__(
        self,
        server: viser.ViserServer,
        on_play: Callable[[], None],
        on_pause: Callable[[], None],
        on_speed: Callable[[float], None],
        on_seek: Callable[[float], None],
    ) -> None:
        gui = server.gui
        with gui.add_folder("Playback"):
            self.buttons = gui.add_button_group("Play", ("Play", "Pause"))
            self.speed = gui.add_slider("Speed", min=0.25, max=4.0, step=0.25, initial_value=1.0)
            self.timeline = gui.add_slider(
                "Timeline", min=0.0, max=100.0, step=0.1, initial_value=0.0
            )

        @self.buttons.on_click
        def _(event: viser.GuiEvent) -> None:
            (on_play if event.target.value == "Play" else on_pause)()

        @self.speed.on_update
        def _(event: viser.GuiEvent) -> None:
            if _from_user(event):
                on_speed(float(event.target.value))

        @self.timeline.on_update
        def _(event: viser.GuiEvent) -> None:
            if _from_user(event):
                on_seek(float(event.target.value) / 100.0)

    def show_time(self, fraction: float) -> None:
        _assign(self.timeline, round(fraction * 100.0, 1))


class EditPanel:
    """The selected obstacle (movable, weight, motion, delete), adding obstacles, undo."""

    def __init__(
        self,
        server: viser.ViserServer,
        on_select: Callable[[str | None], None],
        on_set: Callable[[str, Any, viser.ClientHandle | None], None],
        on_add: Callable[[str, viser.ClientHandle | None], object],
        on_delete: Callable[[viser.ClientHandle | None], object],
        on_undo: Callable[[], None],
    ) -> None:
        gui = server.gui
        with gui.add_folder("Edit"):
            self.selected = gui.add_dropdown(
                "Obstacle", (NO_SELECTION,), initial_value=NO_SELECTION
            )
            self.movable = gui.add_checkbox("Movable", initial_value=True, disabled=True)
            self.weight = gui.add_number(
                "Weight", initial_value=1.0, min=0.01, max=1000.0, step=0.1, disabled=True
            )
            self.motion = gui.add_dropdown("Motion", MOTIONS, initial_value="rigid", disabled=True)
            self.delete = gui.add_button("Delete obstacle", color="red", disabled=True)
            self.add = gui.add_button_group("Add", ("Circle", "Box", "Polygon"))
            self.undo = gui.add_button("Undo", disabled=True)

        @self.selected.on_update
        def _(event: viser.GuiEvent) -> None:
            if _from_user(event):
                value = event.target.value
                on_select(None if value == NO_SELECTION else value)

        @self.movable.on_update
        def _(event: viser.GuiEvent) -> None:
            if _from_user(event):
                on_set("movable", bool(event.target.value), event.client)

        @self.weight.on_update
        def _(event: viser.GuiEvent) -> None:
            if _from_user(event):
                on_set("weight", float(event.target.value), event.client)

        @self.motion.on_update
        def _(event: viser.GuiEvent) -> None:
            if _from_user(event):
                on_set("motion", str(event.target.value), event.client)

        @self.delete.on_click
        def _(event: viser.GuiEvent) -> None:
            on_delete(event.client)

        @self.add.on_click
        def _(event: viser.GuiEvent) -> None:
            on_add(str(event.target.value).lower(), event.client)

        @self.undo.on_click
        def _(_event: viser.GuiEvent) -> None:
            on_undo()

    def show(self, ids: list[str], obstacle: Any | None, can_undo: bool) -> None:
        """Refresh the widgets for the obstacle ids and the selected obstacle (or None)."""
        options = (NO_SELECTION, *ids)
        if tuple(self.selected.options) != options:
            self.selected.options = options
        _assign(self.selected, NO_SELECTION if obstacle is None else obstacle.id)
        disabled = obstacle is None
        for widget in (self.movable, self.weight, self.motion, self.delete):
            widget.disabled = disabled
        if obstacle is not None:
            _assign(self.movable, obstacle.movable)
            _assign(self.weight, obstacle.weight)
            _assign(self.motion, obstacle.motion)
        self.undo.disabled = not can_undo


class FilesPanel:
    """Export world / plan / scene, import a world."""

    def __init__(
        self,
        server: viser.ViserServer,
        on_export_world: Callable[[viser.ClientHandle], None],
        on_export_plan: Callable[[viser.ClientHandle], None],
        on_export_glb: Callable[[viser.ClientHandle], None],
        on_import: Callable[[viser.ClientHandle, str, bytes], object],
    ) -> None:
        gui = server.gui
        with gui.add_folder("Files"):
            self.export_world = gui.add_button("Export world JSON")
            self.export_plan = gui.add_button("Export plan JSON", disabled=True)
            self.export_glb = gui.add_button("Export scene GLB")
            self.import_world = gui.add_upload_button("Import world", mime_type="application/json")

        for button, handler in (
            (self.export_world, on_export_world),
            (self.export_plan, on_export_plan),
            (self.export_glb, on_export_glb),
        ):
            _wire_download(button, handler)

        @self.import_world.on_upload
        def _(event: viser.GuiEvent) -> None:
            if event.client is not None:
                upload = event.target.value
                on_import(event.client, upload.name, upload.content)


def _wire_download(
    button: viser.GuiButtonHandle, handler: Callable[[viser.ClientHandle], None]
) -> None:
    @button.on_click
    def _(event: viser.GuiEvent) -> None:
        if event.client is not None:
            handler(event.client)


__all__ = ["EditPanel", "FilesPanel", "PlaybackPanel", "ResultsPanel", "SolvePanel"]
