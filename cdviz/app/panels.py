"""GUI panels: each class owns one folder of widgets and exposes its handles.

Callbacks here only record what the user asked for and hand it to the app
(the ``on_*`` callables); the app changes the state, and the state's listeners
refresh the panels. Widget updates from the server carry ``event.client is
None`` and are ignored, so refreshing a panel never loops back into an edit.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from typing import Any

import viser
from viser._messages import GuiSliderMark

from cdviz.app.meshes import COLORS, HEAVY_WEIGHT
from cdviz.world import (
    PlannerSettings,
)

OBJECTIVE_LABELS: dict[str, str] = {"mcd": "MCD", "mcr": "MCR", "shortest": "Shortest path"}
STRATEGIES: tuple[str, ...] = ("best", "paper", "two-stage", "mcr-route")
"""The Strategy dropdown's options, spelled as :data:`cdviz.planner.STRATEGIES` (and the
CLI's ``--strategy``); repeated because importing the planner loads CasADi, and the editor
starts without it (tests/test_app_planner.py checks the two agree)."""
STRATEGY_HINT = (
    "best (default): several global candidate routes, each refined and checked; the best "
    "verified plan wins and improvements appear as found. paper: the paper's two-stage "
    "method (plain MPC, then displacement). two-stage: one two-stage run whose MCR stage 1 "
    "follows a weighted grid path. mcr-route: one two-stage run following the exact grid "
    "MCR route."
)
DEFAULT_TIME_BUDGET_S = 1.8
"""The Time budget field's initial value [s]: :data:`cdviz.planner.DEFAULT_TIME_BUDGET`,
repeated because importing the planner loads CasADi, and the editor starts without it
(tests/test_app.py checks the two agree)."""
TIME_BUDGET_RANGE_S = (0.1, 120.0)
"""Allowed values of the Time budget field [s] (viser and the GUI guard enforce them)."""
LABEL_OBJECTIVES = {label: key for key, label in OBJECTIVE_LABELS.items()}
NO_SELECTION = "(none)"
HINTS: dict[str, str] = {
    "M_i": "Overlap weight M_i (the paper's M_i): the cost of driving through movable "
    "obstacles in stage 1, times each obstacle's weight. Larger: fewer overlaps, "
    "longer detours.",
    "horizon": "MPC horizon N: how many steps of dt each stage-1 solve looks ahead.",
    "M_x": "State weight M_x: the cost of distance to the goal along the horizon.",
    "M_u": "Control weight M_u: the cost of control effort (speed and turn rate).",
    "M_g": "Terminal weight M_g: the cost of distance to the goal at the horizon's end.",
}
"""Panel hints for the paper's weights (Section III: M_i, M_x, M_u, M_g, horizon N)."""


def _assign(handle: Any, value: Any) -> None:
    """Set a widget's value (viser's type hints make ``value`` read-only for mypy)."""
    handle.value = value


def _from_user(event: viser.GuiEvent) -> bool:
    return event.client is not None


SETTINGS_DEBOUNCE_S = 0.3
"""Settings changes closer together than this become one revision [s]."""


class Debouncer:
    """Merges changes that arrive within ``delay_s`` of each other into one call.

    Each slider key press used to make a revision (and, with Solve on edit, a solve);
    now a run of presses makes one, :attr:`delay_s` after the last.
    """

    def __init__(self, delay_s: float, flush: Callable[[dict[str, Any], int | None], None]) -> None:
        self.delay_s = delay_s
        self._flush = flush
        self._lock = threading.Lock()
        self._pending: dict[str, Any] = {}
        self._origin: int | None = None
        self._timer: threading.Timer | None = None

    def add(self, changes: dict[str, Any], origin: int | None) -> None:
        with self._lock:
            self._pending.update(changes)
            self._origin = origin
            if self._timer is not None:
                self._timer.cancel()
            self._timer = threading.Timer(self.delay_s, self.flush_now)
            self._timer.daemon = True
            self._timer.start()

    def flush_now(self) -> None:
        """Apply what is pending at once (before a Solve, so it solves what is shown)."""
        with self._lock:
            if self._timer is not None:
                self._timer.cancel()
                self._timer = None
            changes, self._pending = self._pending, {}
            origin = self._origin
        if changes:
            self._flush(changes, origin)


class SolvePanel:
    """Objective, M_i, horizon, advanced weights, Solve, solve on edit, progress."""

    def __init__(
        self,
        server: viser.ViserServer,
        settings: PlannerSettings,
        on_settings: Callable[[dict[str, Any], int | None], None],
        on_solve: Callable[[], object],
    ) -> None:
        gui = server.gui
        self._debounce = Debouncer(SETTINGS_DEBOUNCE_S, on_settings)
        with gui.add_folder("Solve"):
            self.objective = gui.add_dropdown(
                "Objective",
                tuple(OBJECTIVE_LABELS.values()),
                initial_value=OBJECTIVE_LABELS[settings.objective],
            )
            self.m_i = gui.add_slider(
                "M_i",
                min=0.0,
                max=5.0,
                step=0.05,
                initial_value=settings.M_i,
                hint=HINTS["M_i"],
            )
            self.horizon = gui.add_slider(
                "Horizon",
                min=2,
                max=100,
                step=1,
                initial_value=min(settings.horizon, 100),
                hint=HINTS["horizon"],
            )
            with gui.add_folder("Advanced", expand_by_default=False):
                self.m_x = gui.add_number(
                    "M_x",
                    initial_value=settings.M_x,
                    min=0.0,
                    max=1000.0,
                    step=0.05,
                    hint=HINTS["M_x"],
                )
                self.m_u = gui.add_number(
                    "M_u",
                    initial_value=settings.M_u,
                    min=0.0,
                    max=1000.0,
                    step=0.01,
                    hint=HINTS["M_u"],
                )
                self.m_g = gui.add_number(
                    "M_g",
                    initial_value=settings.M_g,
                    min=0.0,
                    max=1.0e6,
                    step=0.5,
                    hint=HINTS["M_g"],
                )
                self.dt = gui.add_number(
                    "dt", initial_value=settings.dt, min=0.01, max=1.0, step=0.01
                )
                self.strategy = gui.add_dropdown(
                    "Strategy", STRATEGIES, initial_value="best", hint=STRATEGY_HINT
                )
                self.time_budget = gui.add_number(
                    "Time budget [s]",
                    initial_value=DEFAULT_TIME_BUDGET_S,
                    min=TIME_BUDGET_RANGE_S[0],
                    max=TIME_BUDGET_RANGE_S[1],
                    step=0.1,
                    hint="Best: no new candidate starts after this many seconds.",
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

        @self.strategy.on_update
        def _(_event: viser.GuiEvent) -> None:
            # The single two-stage runs have no time budget: grey it out.
            self.time_budget.disabled = self.strategy_key != "best"

        @self.solve.on_click
        def _(_event: viser.GuiEvent) -> None:
            self._debounce.flush_now()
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
            self._debounce.add({name: value}, event.client_id)

        return callback

    @property
    def strategy_key(self) -> str:
        """The chosen strategy, :func:`cdviz.planner.solve`'s ``strategy`` (the dropdown's
        value is one of :data:`STRATEGIES`: the GUI guard refuses anything else)."""
        value = str(self.strategy.value)
        return value if value in STRATEGIES else "best"

    @property
    def time_budget_s(self) -> float:
        """The Time budget field [s], clamped to :data:`TIME_BUDGET_RANGE_S`."""
        low, high = TIME_BUDGET_RANGE_S
        return min(max(float(self.time_budget.value), low), high)

    def show_settings(self, settings: PlannerSettings) -> None:
        """Make the widgets show ``settings`` (after an import, undo or another tab)."""
        _assign(self.objective, OBJECTIVE_LABELS[settings.objective])
        _assign(self.m_i, settings.M_i)
        _assign(self.horizon, min(settings.horizon, 100))
        _assign(self.m_x, settings.M_x)
        _assign(self.m_u, settings.M_u)
        _assign(self.m_g, settings.M_g)
        _assign(self.dt, settings.dt)

    def show_progress(self, percent: float, text: str | None = None) -> None:
        _assign(self.progress, min(100.0, max(0.0, percent)))
        if text is not None:
            self.status.content = text


def plan_label(objective: str, strategy: str = "best") -> str:
    """How a kept plan is named: its objective, then the strategy unless it was the
    default (``MCD``, ``MCR, mcr-route``), as ``cdviz solve --strategy`` spells it."""
    label = OBJECTIVE_LABELS.get(objective, objective)
    return label if strategy == "best" else f"{label}, {strategy}"


class ResultsPanel:
    """The last plan's metrics (or why there is none), and a second plan to compare with."""

    def __init__(
        self, server: viser.ViserServer, on_compare: Callable[[str | None], None] | None = None
    ) -> None:
        gui = server.gui
        with gui.add_folder("Results"):
            self.text = gui.add_markdown("No plan yet: press **Solve**.")
            self.compare = gui.add_dropdown(
                "Compare with",
                (NO_SELECTION,),
                initial_value=NO_SELECTION,
                hint="Draw another kept plan (the last one of each objective and strategy) "
                "beside the shown one, with both plans' numbers in one table.",
            )
            self.comparison = gui.add_markdown("")

        @self.compare.on_update
        def _(event: viser.GuiEvent) -> None:
            if _from_user(event) and on_compare is not None:
                value = str(event.target.value)
                on_compare(None if value == NO_SELECTION else value)

    def show(self, markdown: str) -> None:
        self.text.content = markdown

    def show_kept(self, labels: list[str], chosen: str | None) -> None:
        """Offer the kept plans' labels; ``chosen`` is the one drawn (or None)."""
        options = (NO_SELECTION, *labels)
        if tuple(self.compare.options) != options:
            self.compare.options = options
        _assign(self.compare, chosen if chosen in labels else NO_SELECTION)

    def show_comparison(self, markdown: str) -> None:
        self.comparison.content = markdown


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
            self.buttons = gui.add_button_group("Animation", ("Play", "Pause"))
            self.phase = gui.add_markdown("No plan to play.")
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

    def show_phases(self, starts: tuple[float, ...] | None) -> None:
        """Mark where each playback phase starts on the timeline (None: no plan)."""
        # viser 1.1 sets marks only at creation; its (private) prop updates them live.
        timeline: Any = self.timeline
        if starts is None:
            timeline._marks = None
            self.phase.content = "No plan to play."
            return
        names = ("1", "2", "3")  # short: the slide phase is a narrow part of the timeline
        timeline._marks = tuple(
            GuiSliderMark(value=round(100.0 * f, 1), label=name)
            for f, name in zip(starts, names, strict=True)
        )

    def show_phase(self, label: str) -> None:
        self.phase.content = f"**Phase {label}**"


class ViewPanel:
    """Frame the world, the top-down view, and the colour legend."""

    def __init__(self, server: viser.ViserServer, on_frame: Callable[[], None]) -> None:
        gui = server.gui
        with gui.add_folder("View"):
            self.frame = gui.add_button("Frame world", hint="Fit the whole world in the view.")
            self.top_down = gui.add_checkbox(
                "Top-down view",
                initial_value=False,
                hint="Look straight down (the problem is planar; 3D is for looks).",
            )
            self.legend = gui.add_html(legend_html())

        @self.frame.on_click
        def _(_event: viser.GuiEvent) -> None:
            on_frame()

        @self.top_down.on_update
        def _(event: viser.GuiEvent) -> None:
            if _from_user(event):
                on_frame()


LEGEND: tuple[tuple[str, str], ...] = (
    ("movable", "movable"),
    ("heavy", f"heavy (weight >= {HEAVY_WEIGHT:g})"),
    ("fixed", "fixed"),
    ("selected", "selected"),
    ("overlapped", "overlapped by the robot"),
    ("displaced", "displaced"),
    ("ghost", "where a displaced one stood"),
    ("removed", "removed: fades out where it stood"),
)
"""Legend rows: (colour role in :data:`cdviz.app.meshes.COLORS`, text)."""


def legend_html() -> str:
    """Small coloured squares with the meaning of each obstacle colour."""
    rows = []
    for key, text in LEGEND:
        faint = {"ghost": 0.3, "removed": 0.15}
        r, g, b = COLORS["movable"] if key in faint else COLORS[key]
        opacity = faint.get(key, 1.0)
        rows.append(
            f'<div style="display:flex;align-items:center;gap:6px;font-size:12px">'
            f'<span style="width:12px;height:12px;background:rgba({r},{g},{b},{opacity});'
            f'border:1px solid #888;display:inline-block"></span>{text}</div>'
        )
    return '<div style="padding:2px 8px">' + "".join(rows) + "</div>"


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
        # Second in the panel and closed: its header stays above the fold at 1280x800.
        with gui.add_folder("Files", expand_by_default=False):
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


__all__ = [
    "FilesPanel",
    "PlaybackPanel",
    "ResultsPanel",
    "SolvePanel",
    "ViewPanel",
    "legend_html",
    "plan_label",
]
