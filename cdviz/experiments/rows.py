"""The paper's experiments as rows: a world, the settings changed, the paper's numbers.

Each :class:`Experiment` is one row of one of the paper's tables (``GROUPS``);
``FULL`` is every row (each MCR row also run with the paper's plain MPC beside
it), ``QUICK`` a small check on the tutorial world.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from cdviz.plan import Seed

PAPER_MACHINE = (
    "Intel Core i7-10510U CPU @ 1.80GHz x 8, 16 GB RAM, Ubuntu 18.04 LTS; overlap stage "
    "with FORCESPRO (its time is 'essentially the code generation time'), displacement "
    "stage with MATLAB fmincon (about 1 s per overlapping obstacle)"
)


@dataclass(frozen=True)
class Experiment:
    """One solve: a world, the settings changed from its planner, the paper's numbers."""

    key: str
    """Unique name; also the figure and plan file names."""
    group: str
    """The table it belongs to (``GROUPS``)."""
    world: str
    """Shipped world name (or file stem under ``worlds_dir``)."""
    label: str
    """Row label, in the paper's notation."""
    settings: Mapping[str, Any] = field(default_factory=dict)
    """Fields of :class:`PlannerSettings` replaced in the world's planner."""
    weights: str = "file"
    """Obstacle weights: ``file`` as in the world, ``equal`` all set to 1."""
    paper: Mapping[str, Any] = field(default_factory=dict)
    """The paper's numbers for this row (same names as the metrics)."""
    seed: Seed = "default"
    """How the overlap stage is steered: ``default`` (cdviz's :func:`cdviz.plan.solve`
    defaults; MCR follows a weighted grid path) or a ``seed`` value of
    :func:`cdviz.plan.solve` (``off``: the paper's plain MPC)."""


GROUPS: dict[str, str] = {
    "table1": "Table 1: MCD, L-shaped robot, abcd",
    "table2": "Table 2: MCR, L-shaped robot, abcd",
    "disk": "Circular robot, abcd-disk: minimum displacement vs fewest obstacles",
    "scenes": "roomba and world19: solution size and time",
    "weights": "two-rooms: MCR with equal vs object-specific weights (the Discussion)",
    "quick": "Quick check: tutorial, shortest path vs MCD",
}

FULL: tuple[Experiment, ...] = (
    # Table 1. The text: "We set M_x=4.07 and use M_i=0.3, M_i=0.5 and M_i=0.7"; the
    # table's column says M_x. The shortest path ignores the movable obstacles; the
    # text says it displaces 13 obstacles.
    Experiment(
        "t1_shortest",
        "table1",
        "abcd",
        "shortest path",
        {"objective": "shortest", "horizon": 21},
        paper={"overlap_stage_s": 3.75, "total_displacement": 21.71, "displaced_count": 13},
    ),
    Experiment(
        "t1_L11_Mi0.7",
        "table1",
        "abcd",
        "L=11, M_i=0.7",
        {"objective": "mcd", "horizon": 11, "M_i": 0.7},
        paper={"overlap_stage_s": 6.98, "total_displacement": 19.52},
    ),
    Experiment(
        "t1_L21_Mi0.3",
        "table1",
        "abcd",
        "L=21, M_i=0.3",
        {"objective": "mcd", "horizon": 21, "M_i": 0.3},
        paper={"overlap_stage_s": 13.35, "total_displacement": 20.01},
    ),
    Experiment(
        "t1_L21_Mi0.5",
        "table1",
        "abcd",
        "L=21, M_i=0.5",
        {"objective": "mcd", "horizon": 21, "M_i": 0.5},
        paper={"overlap_stage_s": 13.34, "total_displacement": 18.63},
    ),
    Experiment(
        "t1_L21_Mi0.7",
        "table1",
        "abcd",
        "L=21, M_i=0.7",
        {"objective": "mcd", "horizon": 21, "M_i": 0.7},
        paper={"overlap_stage_s": 13.38, "total_displacement": 17.72},
    ),
    # Table 2. The text: M_x=0.5, M_i=0.5 gives 12 obstacles, M_i=0.7 gives 9; the
    # table's rows say M_x=0.5 and M_x=0.9.
    Experiment(
        "t2_shortest",
        "table2",
        "abcd",
        "shortest path",
        {"objective": "shortest", "horizon": 10},
        paper={"overlap_stage_s": 3.69, "displaced_count": 13},
    ),
    Experiment(
        "t2_L10_Mi0.5",
        "table2",
        "abcd",
        "L=10, M_i=0.5",
        {"objective": "mcr", "horizon": 10, "M_i": 0.5},
        paper={"overlap_stage_s": 6.87, "displaced_count": 12},
    ),
    Experiment(
        "t2_L10_Mi0.9",
        "table2",
        "abcd",
        "L=10, M_i=0.9",
        {"objective": "mcr", "horizon": 10, "M_i": 0.9},
        paper={"overlap_stage_s": 6.91, "displaced_count": 9},
    ),
    # The circular robot: "13 obstacles are displaced with the combined displacement
    # magnitude being 3.45 m. An 8-obstacle solution ... 6.61 m".
    Experiment(
        "disk_mcd",
        "disk",
        "abcd-disk",
        "MCD (minimum displacement)",
        {"objective": "mcd"},
        paper={"displaced_count": 13, "total_displacement": 3.45},
    ),
    Experiment(
        "disk_mcr",
        "disk",
        "abcd-disk",
        "MCR (fewest obstacles)",
        {"objective": "mcr"},
        paper={"displaced_count": 8, "total_displacement": 6.61},
    ),
    # "While the overlap stage takes 10.2 seconds for [roomba], the computation time for
    # [world19] is 13.2 seconds"; 2-obstacle and 8-obstacle MCD solutions.
    Experiment(
        "roomba_mcd",
        "scenes",
        "roomba",
        "roomba, MCD",
        {"objective": "mcd"},
        paper={"overlap_stage_s": 10.2, "displaced_count": 2},
    ),
    Experiment(
        "world19_mcd",
        "scenes",
        "world19",
        "world19, MCD",
        {"objective": "mcd"},
        paper={"overlap_stage_s": 13.2, "displaced_count": 8},
    ),
    # The Discussion: 17 obstacles, 6 large and heavy. Equal weights: "a large object
    # must be removed"; heavy ones weighted 10: "removes two smaller obstacles".
    Experiment(
        "rooms_equal",
        "weights",
        "two-rooms",
        "MCR, all weights 1",
        {"objective": "mcr"},
        weights="equal",
        paper={"displaced_count": 1, "heavy_displaced": 1},
    ),
    Experiment(
        "rooms_weighted",
        "weights",
        "two-rooms",
        "MCR, heavy weights 10",
        {"objective": "mcr"},
        paper={"displaced_count": 2, "heavy_displaced": 0},
    ),
)

_PLAIN_TWINS = ("t2_L10_Mi0.5", "t2_L10_Mi0.9", "disk_mcr", "rooms_equal", "rooms_weighted")
# cdviz's MCR follows a weighted grid path by default (beyond the paper); each MCR row is
# also run with the paper's plain MPC (seed="off") beside it.
FULL = tuple(
    row
    for e in FULL
    for row in (
        (e, dataclasses.replace(e, key=f"{e.key}_plain", label=f"{e.label}, plain MPC", seed="off"))
        if e.key in _PLAIN_TWINS
        else (e,)
    )
)

QUICK: tuple[Experiment, ...] = (
    Experiment("quick_shortest", "quick", "tutorial", "shortest path", {"objective": "shortest"}),
    Experiment("quick_mcd", "quick", "tutorial", "MCD", {"objective": "mcd"}),
)
