"""Figures of worlds and plans, drawn like the paper's panels (matplotlib, optional).

The overlap panel shows the trajectory of the overlap stage through the
obstacles at their original poses, with the obstacles it overlaps highlighted;
the displaced panel shows the same trajectory with those obstacles moved (cyan)
and their old poses faint; removed obstacles (``motion="remove"``) are faded and
dashed where they stood, with a legend. matplotlib is the optional extra ``cdviz[plot]``;
it is imported only when a figure is drawn, and only its Agg/SVG canvases are
used (no pyplot, no global backend state), so rendering works headless and
from worker threads.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from cdviz.errors import CdvizError
from cdviz.geometry import footprint
from cdviz.world import Circle, Obstacle, Pose, Shape, World

if TYPE_CHECKING:  # pragma: no cover - typing only
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

STAGES: tuple[str, ...] = ("both", "overlap", "displaced")
"""Which panels to draw: both side by side, or one of them."""
FORMATS: tuple[str, ...] = ("png", "svg", "pdf")
"""File formats :func:`render` writes, chosen by the path's suffix."""
INSTALL_HINT = "drawing figures needs matplotlib: pip install 'cdviz[plot]'"

# Colours: the paper's panels use grey movable obstacles, cyan displaced ones.
MOVABLE = "#9a9a9a"
FIXED = "#2b2b2b"
HEAVY = "#8b5a2b"
OVERLAPPED = "#e4572e"
DISPLACED = "#27c4d9"
START = "#2a9d3f"
GOAL = "#d62828"
ROBOT = "#1f4e9c"
REMOVED_ALPHA = 0.15
"""Opacity of a removed obstacle's fill."""
REMOVED_STYLE: dict[str, Any] = {
    # The fill fades; the dashed outline stays visible so the ghost reads as an obstacle.
    "facecolor": (*(int(MOVABLE[k : k + 2], 16) / 255 for k in (1, 3, 5)), REMOVED_ALPHA),
    "edgecolor": "#555555",
    "ls": "--",
    "lw": 0.8,
}
"""How a removed obstacle is drawn on the displaced panel: faded, dashed, where it stood."""
STACK_ASPECT = 2.0
"""Worlds wider than this (width / height) draw their two panels one above the other."""
FOOTPRINTS = 18
"""About how many robot footprints are drawn along a trajectory."""


@dataclass(frozen=True)
class PlanDrawing:
    """The parts of a plan a figure draws, read from a Plan or a Plan JSON v1 dict."""

    states: np.ndarray
    """Robot poses x_0 .. x_T, (T + 1, 3)."""
    displaced: tuple[tuple[str, Pose, Pose], ...] = ()
    """(obstacle id, from pose, to pose) of each displaced obstacle."""
    touched: tuple[str, ...] = ()
    """Obstacles the trajectory overlaps with their exact shapes: the displaced and the
    unresolved ones (and any listed under a top-level ``touched``). Obstacles that only the
    overlap stage's conservative circle covers touched are not highlighted."""
    unresolved: tuple[str, ...] = ()
    """Overlapped obstacles the displacement stage could not clear."""
    removed: tuple[str, ...] = ()
    """Obstacles lifted away (``displaced`` entries with ``"removed": true``); they are
    also in ``displaced``, moving nowhere."""
    objective: str = ""
    """``mcd``, ``mcr`` or ``shortest``; empty when unknown."""
    metrics: Mapping[str, Any] = field(default_factory=dict)
    """The plan's metrics (Plan JSON v1 names)."""
    verified: bool | None = None
    """Whether the plan passed the exact check; None when the plan does not say."""

    @classmethod
    def of(cls, plan: Any) -> PlanDrawing:
        """Read a Plan object (anything with ``to_dict()``) or a Plan JSON v1 dict.

        Raises:
            CdvizError: when the plan has no states or a malformed displacement.
        """
        data = plan.to_dict() if hasattr(plan, "to_dict") else plan
        if not isinstance(data, Mapping):
            raise CdvizError(
                f"cannot draw a plan of type {type(plan).__name__}; "
                "expected a cdviz Plan or a Plan JSON v1 dict"
            )
        states = np.asarray(data.get("states", []), dtype=float)
        if states.ndim != 2 or states.shape[1] != 3 or len(states) == 0:
            raise CdvizError(
                f"plan.states: expected a list of [x, y, theta] poses, got shape {states.shape}"
            )
        displaced: list[tuple[str, Pose, Pose]] = []
        removed: list[str] = []
        for k, item in enumerate(data.get("displaced", [])):
            try:
                a = tuple(float(v) for v in item["from"])
                b = tuple(float(v) for v in item["to"])
                displaced.append((str(item["id"]), (a[0], a[1], a[2]), (b[0], b[1], b[2])))
                if item.get("removed", False) is True:
                    removed.append(str(item["id"]))
            except (KeyError, TypeError, ValueError, IndexError, AttributeError) as error:
                raise CdvizError(
                    f"plan.displaced[{k}]: expected {{id, from: [x, y, theta], to: [x, y, theta]}}"
                    f", got {item!r}"
                ) from error
        moved = [d[0] for d in displaced]
        unresolved = tuple(
            str(u["id"]) if isinstance(u, Mapping) else str(u) for u in data.get("unresolved", [])
        )
        touched = tuple(
            dict.fromkeys([*(str(t) for t in data.get("touched", [])), *moved, *unresolved])
        )
        verified = data.get("verified")
        return cls(
            states=states,
            displaced=tuple(displaced),
            touched=touched,
            unresolved=unresolved,
            removed=tuple(removed),
            objective=str(data.get("objective", "")),
            metrics=dict(data.get("metrics", {})),
            verified=None if verified is None else bool(verified),
        )


def _matplotlib() -> tuple[type, type]:
    """matplotlib's Figure and Agg canvas classes, or a CdvizError with the install hint."""
    try:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
    except ImportError as error:
        raise CdvizError(INSTALL_HINT) from error
    return Figure, FigureCanvasAgg


def figure(
    world: World,
    plan: Any = None,
    *,
    size: tuple[int, int] = (1600, 800),
    stage: str = "both",
    dpi: int = 100,
    title: str | None = None,
) -> Figure:
    """Draw a world, and a plan on it, as a matplotlib Figure (not saved).

    Args:
        world: the world (obstacles at their original poses).
        plan: a Plan, a Plan JSON v1 dict, or None to draw the world alone.
        size: figure size (width, height) [pixels] at ``dpi``.
        stage: ``both`` (overlap and displaced panels side by side, or one above the
            other for worlds wider than ``STACK_ASPECT``), ``overlap`` or ``displaced``.
            A world without a plan is one panel.
        dpi: dots per inch; only fixes the font scale against ``size``.
        title: figure title; by default the world, objective and metrics.

    Raises:
        CdvizError: matplotlib missing, a bad stage or size, or a malformed plan.
    """
    if stage not in STAGES:
        raise CdvizError(f"stage: found {stage!r}; allowed values are {', '.join(STAGES)}")
    width, height = (int(v) for v in size)
    if not (16 <= width <= 20000 and 16 <= height <= 20000):
        raise CdvizError(f"size: found {tuple(size)!r}; expected (width, height) in 16..20000 px")
    view = None if plan is None else PlanDrawing.of(plan)
    if view is not None:
        known = {o.id for o in world.obstacles}
        strangers = [i for i in (*view.touched, *view.unresolved) if i not in known]
        if strangers:
            raise CdvizError(
                f"the plan names obstacles {sorted(set(strangers))} that world "
                f"{world.name!r} does not have; was it solved for another world?"
            )
    Figure, FigureCanvasAgg = _matplotlib()
    fig = Figure(figsize=(width / dpi, height / dpi), dpi=dpi, layout="constrained")
    FigureCanvasAgg(fig)
    panels = ["world"] if view is None else ["overlap", "displaced"] if stage == "both" else [stage]
    # Wide worlds (a corridor like abcd) stack their two panels; others sit side by side.
    stacked = len(panels) == 2 and world_aspect(world) > STACK_ASPECT
    grid = fig.subplots(len(panels), 1) if stacked else fig.subplots(1, len(panels), squeeze=False)
    axes = list(np.ravel(grid))
    for ax, panel in zip(axes, panels, strict=True):
        _draw_panel(ax, world, view, panel)
    fig.suptitle(title if title is not None else _title(world, view), fontsize="medium")
    return fig


def world_aspect(world: World) -> float:
    """Width / height of the world's bounds."""
    xmin, ymin, xmax, ymax = world.bounds
    return (xmax - xmin) / (ymax - ymin)


def render(
    world: World,
    plan: Any,
    path: str | Path,
    *,
    size: tuple[int, int] = (1600, 800),
    stage: str = "both",
    dpi: int = 100,
    title: str | None = None,
) -> Path:
    """Write a figure of a world (and a plan) as PNG, SVG or PDF, by the path's suffix.

    A PNG is exactly ``size`` pixels; an SVG or PDF has the same size in points
    scaled by 72 / ``dpi``.

    Args:
        world: the world.
        plan: a Plan, a Plan JSON v1 dict, or None to draw the world alone.
        path: output file; its suffix picks the format (``FORMATS``).
        size, stage, dpi, title: as for :func:`figure`.

    Returns:
        The path written.

    Raises:
        CdvizError: an unknown suffix, matplotlib missing, or what :func:`figure` raises.
    """
    path = Path(path)
    fmt = path.suffix.lower().lstrip(".")
    if fmt not in FORMATS:
        raise CdvizError(
            f"{path}: found suffix {path.suffix or '<none>'!r}; "
            f"allowed are {', '.join('.' + f for f in FORMATS)}"
        )
    fig = figure(world, plan, size=size, stage=stage, dpi=dpi, title=title)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, format=fmt, dpi=dpi)
    return path


# --------------------------------------------------------------------------- drawing


def _title(world: World, view: PlanDrawing | None) -> str:
    if view is None:
        movable = len(world.movable)
        return (
            f"{world.name}: {len(world.obstacles)} obstacles ({movable} movable), "
            f"robot {world.robot.shape.type} / {world.robot.model}"
        )
    m = view.metrics
    parts = [f"{world.name}: {view.objective or 'plan'}"]
    if "displaced_count" in m:
        count = m["displaced_count"]
        if isinstance(count, (int, float)) and not isinstance(count, bool):
            count = int(count) - len(view.removed)  # the count includes removals
        parts.append(f"{count} displaced")
    if view.removed:
        parts.append(f"{len(view.removed)} removed (faded)")
    if "total_displacement" in m:
        parts.append(f"{float(m['total_displacement']):.2f} m total displacement")
    if "path_length" in m:
        parts.append(f"path {float(m['path_length']):.2f} m")
    if "overlap_stage_s" in m:
        parts.append(f"overlap stage {float(m['overlap_stage_s']):.2f} s")
    if view.unresolved:
        parts.append(f"{len(view.unresolved)} unresolved (hatched)")
    if view.verified is not None:
        parts.append("verified" if view.verified else "NOT verified")
    return ", ".join(parts)


def _outline(shape: Shape, pose: Sequence[float]) -> np.ndarray:
    """World-frame outline (N, 2) of a shape at a pose."""
    return np.asarray(footprint(shape, pose).exterior.coords, dtype=float)


def _patch(shape: Shape, pose: Sequence[float], **style: Any) -> Any:
    from matplotlib.patches import Circle as CirclePatch
    from matplotlib.patches import Polygon as PolygonPatch

    if isinstance(shape, Circle):
        return CirclePatch((pose[0], pose[1]), shape.radius, **style)
    return PolygonPatch(_outline(shape, pose), closed=True, **style)


def _obstacle_colour(obstacle: Obstacle) -> str:
    if not obstacle.movable:
        return FIXED
    return HEAVY if obstacle.weight > 1.0 else MOVABLE


def _draw_panel(ax: Axes, world: World, view: PlanDrawing | None, panel: str) -> None:
    xmin, ymin, xmax, ymax = world.bounds
    span = max(xmax - xmin, ymax - ymin)
    ax.add_patch(
        _patch_rect(xmin, ymin, xmax - xmin, ymax - ymin, fill=False, edgecolor="black", lw=1.2)
    )
    touched = set(view.touched) if view is not None else set()
    removed = set(view.removed) if view is not None else set()
    moved = {d[0]: d for d in view.displaced if d[0] not in removed} if view is not None else {}
    unresolved = set(view.unresolved) if view is not None else set()
    for obstacle in world.obstacles:
        colour = _obstacle_colour(obstacle)
        if panel == "displaced" and obstacle.id in removed:
            # Gone: a faint ghost with a dashed outline where it stood.
            ax.add_patch(
                _patch(obstacle.shape, obstacle.pose, gid=f"removed:{obstacle.id}", **REMOVED_STYLE)
            )
            continue
        if panel == "displaced" and obstacle.id in moved:
            _, old, new = moved[obstacle.id]
            ax.add_patch(
                _patch(obstacle.shape, old, facecolor=colour, edgecolor="black", alpha=0.18, lw=0.6)
            )
            ax.add_patch(
                _patch(obstacle.shape, new, facecolor=DISPLACED, edgecolor="black", lw=0.8)
            )
            ax.annotate(
                "",
                xy=(new[0], new[1]),
                xytext=(old[0], old[1]),
                arrowprops={"arrowstyle": "->", "color": "#11707d", "lw": 1.0},
            )
            continue
        highlight = panel == "overlap" and obstacle.id in touched
        stuck = panel == "displaced" and obstacle.id in unresolved
        ax.add_patch(
            _patch(
                obstacle.shape,
                obstacle.pose,
                facecolor=OVERLAPPED if highlight else colour,
                edgecolor=OVERLAPPED if stuck else "black",
                hatch="xx" if stuck else None,
                ls=":" if obstacle.removable else "-",  # may be lifted away
                lw=1.5 if stuck else 0.8 if highlight else 0.5,
                alpha=0.9,
            )
        )
    shape = world.robot.shape
    if view is not None:
        states = view.states
        ax.plot(states[:, 0], states[:, 1], color=ROBOT, lw=1.2, zorder=4)
        stride = max(1, math.ceil((len(states) - 1) / FOOTPRINTS))
        for pose in states[stride:-1:stride]:
            ax.add_patch(
                _patch(shape, pose, fill=False, edgecolor=ROBOT, lw=0.7, alpha=0.6, zorder=4)
            )
        ax.add_patch(
            _patch(shape, states[-1], fill=False, edgecolor=ROBOT, lw=1.2, ls="--", zorder=4)
        )
    for pose, colour in ((world.robot.start, START), (world.robot.goal, GOAL)):
        ax.add_patch(
            _patch(shape, pose, facecolor=colour, edgecolor="black", alpha=0.75, lw=0.8, zorder=5)
        )
        arrow = max(shape.extent, 0.02 * span)
        ax.annotate(
            "",
            xy=(pose[0] + arrow * math.cos(pose[2]), pose[1] + arrow * math.sin(pose[2])),
            xytext=(pose[0], pose[1]),
            arrowprops={"arrowstyle": "-|>", "color": "black", "lw": 1.0},
            zorder=6,
        )
    if panel == "displaced" and view is not None and view.removed:
        _removal_legend(ax, bool(moved))
    margin = 0.03 * span
    ax.set_xlim(xmin - margin, xmax + margin)
    ax.set_ylim(ymin - margin, ymax + margin)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(
        {
            "world": "world",
            "overlap": "overlap stage: trajectory and overlapped obstacles",
            "displaced": "displacement stage: displaced obstacles (cyan)"
            + (", removed ones faded" if view is not None and view.removed else ""),
        }[panel],
        fontsize="small",
    )


def _removal_legend(ax: Axes, any_moved: bool) -> None:
    """A legend telling removed obstacles (faded, dashed) from displaced ones (cyan)."""
    from matplotlib.patches import Patch

    handles = [Patch(label="removed", **REMOVED_STYLE)]
    if any_moved:
        handles.insert(0, Patch(facecolor=DISPLACED, edgecolor="black", lw=0.8, label="displaced"))
    ax.legend(handles=handles, loc="upper right", fontsize="x-small", framealpha=0.8)


def _patch_rect(x: float, y: float, w: float, h: float, **style: Any) -> Any:
    from matplotlib.patches import Rectangle

    return Rectangle((x, y), w, h, **style)


__all__ = ["FORMATS", "STACK_ASPECT", "STAGES", "PlanDrawing", "figure", "render", "world_aspect"]
