"""The ``cdviz`` command: one subcommand per job, each a ``_cmd_<name>(args) -> int``.

Exit codes: 0 success, 2 bad input (an invalid world, a usage error), 1 other
failures. Errors are one line on stderr, ``error: <file>: <field>: found <value>;
<allowed>``.

To add a command, write ``_add_<name>(subparsers)`` that registers its parser with
``func=_cmd_<name>`` and call it from :func:`build_parser`.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
from collections import Counter
from collections.abc import Sequence
from typing import TYPE_CHECKING, TextIO

from cdviz import __version__
from cdviz.errors import CdvizError, WorldError
from cdviz.world import (
    MAX_COORDINATE,
    MAX_FILE_BYTES,
    MAX_JSON_DEPTH,
    MAX_OBSTACLES,
    MAX_POLYGON_VERTICES,
    MIN_LIMIT,
    MIN_SHAPE_SIZE,
    Box,
    Circle,
    PlannerSettings,
    Shape,
    World,
    load_world,
    shipped_worlds,
)

if TYPE_CHECKING:
    from cdviz.plan import Plan

EXIT_OK = 0
EXIT_FAILURE = 1
EXIT_BAD_INPUT = 2

DESCRIPTION_WIDTH = 100
"""Longest description `cdviz info` prints [characters]."""
WORLD_HELP = "a world file, or the name of a shipped world ({names})"


def _world_help() -> str:
    try:
        names = ", ".join(shipped_worlds())
    except OSError:  # pragma: no cover - a broken install still gets help
        names = "none found"
    return WORLD_HELP.format(names=names)


def _printable(text: str, stream: TextIO) -> str:
    """The text with what the stream cannot encode backslash-escaped.

    A file name from the command line may hold undecodable bytes (as lone
    surrogates) and a terminal may not be UTF-8; printing must not raise.
    """
    encoding = getattr(stream, "encoding", None) or "utf-8"
    return text.encode(encoding, "backslashreplace").decode(encoding, "replace")


def _say(line: str) -> None:
    """Print one line to stdout, escaping control characters and what it cannot encode.

    World names and descriptions are the file's text: an escape sequence in
    them must not reach the terminal as one.
    """
    if not line.isprintable():
        line = "".join(c if c.isprintable() else repr(c)[1:-1] for c in line)
    print(_printable(line, sys.stdout))


def _error(message: object) -> None:
    """Print one error line to stderr (escaping what it cannot show)."""
    print(_printable(f"error: {message}", sys.stderr), file=sys.stderr)


# --------------------------------------------------------------------------- validate


def _add_validate(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "validate",
        help="check world files; one line per world",
        description="Check world files against world format v1. Prints one OK line per valid "
        "world and one error line (stderr) per invalid one; exits 2 if any is invalid.",
        epilog=f"Caps: files up to {MAX_FILE_BYTES} bytes, {MAX_OBSTACLES} obstacles, "
        f"{MAX_POLYGON_VERTICES} vertices per polygon, |coordinates| <= {MAX_COORDINATE:g} m, "
        f"nesting <= {MAX_JSON_DEPTH}. Floors: shapes >= {MIN_SHAPE_SIZE:g} m across, robot "
        f"limits >= {MIN_LIMIT:g}. Files are UTF-8 without a byte-order mark. "
        "The JSON Schema ships as cdviz/schema/world.schema.json.",
    )
    parser.add_argument("worlds", nargs="+", metavar="WORLD", help=_world_help())
    parser.set_defaults(func=_cmd_validate)


def _cmd_validate(args: argparse.Namespace) -> int:
    status = EXIT_OK
    for argument in args.worlds:
        try:
            world = load_world(argument)
        except WorldError as error:
            _error(error)
            status = EXIT_BAD_INPUT
            continue
        _say(
            f"OK {argument}: {world.name!r}, {len(world.obstacles)} obstacles "
            f"({len(world.movable)} movable, {len(world.fixed)} fixed)"
        )
    return status


# --------------------------------------------------------------------------- info


def _add_info(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "info",
        help="print a short summary of a world",
        description="Print a summary table of a world: bounds, robot, obstacles, planner.",
    )
    parser.add_argument("world", metavar="WORLD", help=_world_help())
    parser.set_defaults(func=_cmd_info)


def _num(value: float) -> str:
    return f"{value:g}"


def _pose(pose: Sequence[float]) -> str:
    return f"({_num(pose[0])}, {_num(pose[1])}, {_num(pose[2])} rad)"


def describe_shape(shape: Shape) -> str:
    """A short human description of a shape, e.g. ``box 0.6 x 0.4 m``."""
    if isinstance(shape, Circle):
        return f"circle r={_num(shape.radius)} m"
    if isinstance(shape, Box):
        return f"box {_num(shape.size[0])} x {_num(shape.size[1])} m"
    return f"polygon, {len(shape.vertices)} vertices, area {_num(round(shape.area, 4))} m^2"


def info_rows(world: World) -> list[tuple[str, str]]:
    """The (label, value) rows that ``cdviz info`` prints for a world."""
    from cdviz.dynamics import DEFAULT_LIMITS

    xmin, ymin, xmax, ymax = world.bounds
    limits = {**DEFAULT_LIMITS[world.robot.model], **world.robot.limits}
    movable = world.movable
    heavy = [o for o in movable if o.weight > 1.0]
    kinds = Counter(o.shape.type for o in world.obstacles)
    motions = Counter(o.motion for o in movable)
    p = world.planner
    rows = [
        ("name", world.name),
        (
            "bounds",
            f"x {_num(xmin)} .. {_num(xmax)}, y {_num(ymin)} .. {_num(ymax)} "
            f"({_num(xmax - xmin)} x {_num(ymax - ymin)} m)",
        ),
        ("robot shape", describe_shape(world.robot.shape)),
        (
            "robot model",
            f"{world.robot.model}, limits "
            + ", ".join(f"{k}={_num(v)}" for k, v in limits.items()),
        ),
        ("start", _pose(world.robot.start)),
        ("goal", _pose(world.robot.goal)),
        (
            "straight line",
            f"{_num(round(math.dist(world.robot.start[:2], world.robot.goal[:2]), 3))} m",
        ),
        (
            "obstacles",
            f"{len(world.obstacles)}: {len(movable)} movable, {len(world.fixed)} fixed, "
            f"{len(heavy)} heavy (movable, weight > 1)",
        ),
        ("shape types", ", ".join(f"{k} {kinds[k]}" for k in sorted(kinds)) or "none"),
        ("motions", ", ".join(f"{k} {motions[k]}" for k in sorted(motions)) or "none"),
        (
            "planner",
            f"objective {p.objective}, horizon {p.horizon}, dt {_num(p.dt)} s, "
            f"M_x {_num(p.M_x)}, M_i {_num(p.M_i)}, M_u {_num(p.M_u)}, M_g {_num(p.M_g)}",
        ),
    ]
    if world.description:
        text = " ".join(world.description.split())
        if len(text) > DESCRIPTION_WIDTH:
            text = text[: DESCRIPTION_WIDTH - 3].rstrip() + "..."
        rows.insert(1, ("description", text))
    return rows


def _cmd_info(args: argparse.Namespace) -> int:
    try:
        world = load_world(args.world)
    except WorldError as error:
        _error(error)
        return EXIT_BAD_INPUT
    rows = info_rows(world)
    width = max(len(label) for label, _ in rows)
    for label, value in rows:
        _say(f"{label:<{width}}  {value}")
    return EXIT_OK


# --------------------------------------------------------------------------- solve

TWO_STAGE_OBJECTIVES = ("mcd", "mcr", "shortest")
STRATEGIES = ("best", "paper", "two-stage", "mcr-route")
"""``--strategy`` values (:data:`cdviz.planner.STRATEGIES`; not imported: it loads CasADi)."""
DEFAULT_TIME_BUDGET_S = 1.8
"""``--time-budget`` default shown in the help (:data:`cdviz.planner.DEFAULT_TIME_BUDGET`)."""
REFERENCE_OBJECTIVES = ("mcr-exact", "mcd-reference")


def _add_solve(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "solve",
        help="plan a path through movable obstacles and displace them; print a summary",
        description="Plan on a world: by default the near-optimal planner (global candidate "
        "routes, each refined by the MPC, displaced and exactly verified; the best verified "
        "plan wins, each improvement is printed on stderr as it is found); --strategy paper "
        "runs the paper's two-stage method once. Options override the world's planner block. "
        "Exits 0 for "
        "a verified plan, 1 when the solve fails or the plan does not verify (the plan is "
        "still written, marked unverified), 2 for an invalid world.",
    )
    parser.add_argument("world", metavar="WORLD", help=_world_help())
    parser.add_argument(
        "--objective",
        choices=TWO_STAGE_OBJECTIVES + REFERENCE_OBJECTIVES,
        help="mcd (least displacement), mcr (fewest obstacles), shortest (the baseline), "
        "or a grid reference: mcr-exact, mcd-reference",
    )
    parser.add_argument("--horizon", type=int, metavar="L", help="MPC look-ahead [steps]")
    parser.add_argument("--mi", type=float, metavar="X", help="overlap weight M_i")
    parser.add_argument("--mx", type=float, metavar="X", help="state weight M_x")
    parser.add_argument("--mu", type=float, metavar="X", help="control weight M_u")
    parser.add_argument("--mg", type=float, metavar="X", help="goal weight M_g")
    parser.add_argument("--dt", type=float, metavar="S", help="MPC step [s]")
    parser.add_argument(
        "--stage",
        choices=("all", "overlap"),
        default="all",
        help="'overlap' runs stage 1 only and prints its summary",
    )
    parser.add_argument(
        "--resolution", type=float, default=0.1, help="grid resolution of the references [m]"
    )
    parser.add_argument(
        "--strategy",
        choices=STRATEGIES,
        default="best",
        help="'best' (default: candidates, refinement, repair; the best verified plan wins), "
        "'paper' (the paper's two-stage method unchanged), 'two-stage' (one run, MCR stage 1 "
        "following a weighted grid path), 'mcr-route' (one run following the exact grid MCR "
        "route)",
    )
    parser.add_argument(
        "--time-budget",
        type=float,
        metavar="S",
        help="--strategy best: no new candidate starts after S seconds (default "
        f"{DEFAULT_TIME_BUDGET_S:g}) [s]",
    )
    parser.add_argument("-o", "--output", metavar="PLAN.json", help="write the plan as JSON")
    parser.add_argument("-v", "--verbose", action="store_true", help="show the solver log")
    parser.set_defaults(func=_cmd_solve)


def planner_settings(world: World, args: argparse.Namespace) -> PlannerSettings:
    """The world's planner block with the command-line overrides applied (and checked)."""
    overrides = {
        "objective": args.objective if args.objective in TWO_STAGE_OBJECTIVES else None,
        "horizon": args.horizon,
        "M_i": args.mi,
        "M_x": args.mx,
        "M_u": args.mu,
        "M_g": args.mg,
        "dt": args.dt,
    }
    try:  # PlannerSettings checks itself; name the flag, not the field, in the error
        settings = dataclasses.replace(
            world.planner, **{k: v for k, v in overrides.items() if v is not None}
        )
    except WorldError as error:
        flag = f"--{error.field.lower().replace('_', '')}"
        raise WorldError(flag, "", error.value, error.allowed) from None
    return settings


def _progress_printer(enabled: bool):
    """A progress callback that redraws one stderr line per stage (only on a terminal)."""
    if not enabled:
        return None
    last: dict[str, int] = {}

    def report(stage: str, fraction: float) -> None:
        percent = int(100 * fraction)
        if last.get(stage) == percent:
            return
        last[stage] = percent
        print(f"\r{stage:<13} {percent:3d} %", end="" if percent < 100 else "\n", file=sys.stderr)

    return report


def plan_rows(plan: Plan) -> list[tuple[str, str]]:
    """The (label, value) rows that ``cdviz solve`` prints for a plan."""
    m = plan.metrics
    rows = [
        ("world", plan.world),
        ("objective", plan.objective),
        ("reached goal", f"{'yes' if m.reached_goal else 'no'} (error {m.goal_error:.3f} m)"),
        ("displaced obstacles", str(m.displaced_count)),
        ("total displacement", f"{m.total_displacement:.3f} m"),
        ("total rotation", f"{m.total_rotation:.3f} rad"),
        ("path length", f"{m.path_length:.3f} m"),
        ("overlap stage", f"{m.overlap_stage_s:.3f} s ({plan.overlap.status})"),
        ("displacement stage", f"{m.displacement_stage_s:.3f} s"),
        ("verified", "yes" if plan.verified else "NO"),
    ]
    ref = m.extras
    if "reference_s" in ref:  # a grid reference: its search replaces the overlap stage
        rows[7] = (
            "reference search",
            f"{ref['reference_s']:.3f} s ({ref.get('reference_status', 'done')}, "
            f"cost {ref.get('reference_cost')}, lower bound {ref.get('reference_lower_bound')})",
        )
    if plan.displaced:
        rows.insert(4, ("moved", ", ".join(d.id for d in plan.displaced)))
    return rows


def _print_rows(rows: Sequence[tuple[str, str]]) -> None:
    width = max(len(label) for label, _ in rows)
    for label, value in rows:
        print(f"{label:<{width}}  {value}")


def _check_strategy_flags(args: argparse.Namespace) -> None:
    """Refuse flags that mean nothing for the chosen strategy (one spelling per option)."""
    if args.time_budget is not None:
        if args.strategy != "best":
            raise WorldError(
                "--time-budget",
                "",
                args.time_budget,
                f"--time-budget bounds --strategy best only: drop it with --strategy "
                f"{args.strategy}",
            )
        if not (math.isfinite(args.time_budget) and args.time_budget > 0):
            raise WorldError("--time-budget", "", args.time_budget, "a number of seconds > 0")


def _improvement_printer():
    """An ``on_improved`` callback that prints each better verified plan on stderr."""
    last: list[Plan] = []

    def report(plan: Plan) -> None:
        m = plan.metrics
        figure = (
            f"weighted count {m.displaced_weight:g}, {m.total_displacement:.3f} m"
            if plan.objective == "mcr"
            else f"{m.total_displacement:.3f} m"
        )
        if last:
            b = last[-1].metrics
            was = (
                f"weighted count {b.displaced_weight:g}, {b.total_displacement:.3f} m"
                if plan.objective == "mcr"
                else f"{b.total_displacement:.3f} m"
            )
            line = f"improved: {was} -> {figure}"
        else:
            line = f"improved: first verified plan, {figure}"
        candidate = m.extras.get("candidate")
        print(line + (f" ({candidate})" if candidate else ""), file=sys.stderr, flush=True)
        last.append(plan)

    return report


def _run_planner(world: World, settings: PlannerSettings, args: argparse.Namespace) -> Plan:
    progress = _progress_printer(sys.stderr.isatty())
    if args.objective in REFERENCE_OBJECTIVES:
        from cdviz.compare import reference_plan

        return reference_plan(world, args.objective, args.resolution)
    if args.strategy != "best":
        # planner.solve(strategy=...) is this call with the strategy's steering; calling it
        # here keeps -v (the solver log).
        from cdviz.plan import solve as two_stage
        from cdviz.planner import SEED_OF

        seed = SEED_OF[args.strategy]
        return two_stage(world, settings, progress=progress, verbose=args.verbose, seed=seed)
    from cdviz.planner import DEFAULT_TIME_BUDGET, solve

    budget = args.time_budget if args.time_budget is not None else DEFAULT_TIME_BUDGET
    plan = solve(
        world, settings, time_budget=budget, progress=progress, on_improved=_improvement_printer()
    )
    if args.verbose:
        for candidate in plan.metrics.extras.get("candidates", ()) or ():
            print(f"candidate: {candidate}", file=sys.stderr)
    return plan


def _cmd_solve(args: argparse.Namespace) -> int:
    _check_strategy_flags(args)
    world = load_world(args.world)
    settings = planner_settings(world, args)
    if args.stage == "overlap":
        return _solve_overlap_only(world, settings, args)
    plan = _run_planner(world, settings, args)
    _print_rows(plan_rows(plan))
    if args.output:
        from cdviz.plan import save_plan

        save_plan(plan, args.output)
        print(f"plan written to {args.output}")
    if plan.verified:
        return EXIT_OK
    for problem in plan.problems:
        _error(problem)
    return EXIT_FAILURE


def _solve_overlap_only(world: World, settings: PlannerSettings, args: argparse.Namespace) -> int:
    import numpy as np

    from cdviz.overlap import run_overlap_stage

    result = run_overlap_stage(world, settings, verbose=args.verbose)
    steps = np.asarray(result.step_ms) if result.step_ms else np.zeros(1)
    _print_rows(
        [
            ("world", world.name),
            ("objective", settings.objective),
            ("status", f"{result.status}: {result.message}" if result.message else result.status),
            ("MPC steps", str(len(result.controls))),
            ("touched obstacles", f"{len(result.touched)} ({', '.join(result.touched)})"),
            ("summed overlap", f"{result.summed_overlap:.3f} m"),
            ("build", f"{result.build_s:.3f} s"),
            ("MPC loop", f"{result.solve_s:.3f} s"),
            (
                "per step",
                f"median {np.median(steps):.2f} ms, p95 {np.percentile(steps, 95):.2f} ms",
            ),
        ]
    )
    if args.output:
        import json
        from pathlib import Path

        Path(args.output).write_text(json.dumps(result.to_dict(), indent=2) + "\n")
        print(f"overlap result written to {args.output}")
    return EXIT_OK if result.reached_goal else EXIT_FAILURE


# --------------------------------------------------------------------------- serve


def _add_serve(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "serve",
        help="open the interactive editor in the browser (viser)",
        description="Start the editor: drag obstacles, start and goal; solve in a worker "
        "thread; watch the trajectory and the displaced obstacles.",
    )
    parser.add_argument("world", nargs="?", default="abcd", metavar="WORLD", help=_world_help())
    parser.add_argument("--host", default="127.0.0.1", help="address to bind (default 127.0.0.1)")
    parser.add_argument("--port", type=int, default=8080, help="port (default 8080)")
    parser.add_argument(
        "--allow-origin",
        action="append",
        default=[],
        metavar="ORIGIN",
        help="also accept browser connections from this origin (e.g. http://lab-pc:8080; "
        "repeatable; '*' accepts any). By default only pages served by this editor may "
        "connect, so other web pages cannot drive it.",
    )
    parser.set_defaults(func=_cmd_serve)


def _cmd_serve(args: argparse.Namespace) -> int:
    load_world(args.world)  # a bad world fails here with the usual one-line error
    from cdviz.app import serve

    serve(args.world, host=args.host, port=args.port, allow_origins=args.allow_origin)
    return EXIT_OK


# --------------------------------------------------------------------------- render


def _add_render(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "render",
        help="draw a world and a plan like the paper's figures (PNG, SVG, PDF)",
        description="Draw a world, and a plan if given: the trajectory with overlapped "
        "obstacles, then the displaced obstacles in cyan with their old poses faint. "
        "Needs matplotlib (pip install 'cdviz[plot]').",
    )
    parser.add_argument("world", metavar="WORLD", help=_world_help())
    parser.add_argument("plan", nargs="?", metavar="PLAN.json", help="a plan written by solve")
    parser.add_argument("-o", "--output", required=True, help="out.png, out.svg or out.pdf")
    parser.add_argument("--size", default="1600x800", help="WIDTHxHEIGHT in pixels")
    parser.add_argument("--stage", choices=("both", "overlap", "displaced"), default="both")
    parser.set_defaults(func=_cmd_render)


def _cmd_render(args: argparse.Namespace) -> int:
    from cdviz.render import render

    world = load_world(args.world)
    try:
        width, height = (int(v) for v in args.size.lower().split("x"))
    except ValueError:
        raise WorldError("--size", "", args.size, "expected WIDTHxHEIGHT, e.g. 1600x800") from None
    plan = None
    if args.plan:
        from cdviz.plan import load_plan

        plan = load_plan(args.plan)
    path = render(world, plan, args.output, size=(width, height), stage=args.stage)
    print(f"wrote {path}")
    return EXIT_OK


# --------------------------------------------------------------------------- experiments


def _add_experiments(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "experiments",
        help="reproduce the paper's tables on the shipped worlds; write a report",
        description="Run the paper's experiments (tables 1 and 2, the disk robot, roomba, "
        "world19, two-rooms) and write report.md, results.json and figures. Exits 1 if any "
        "row gave no verified plan. Options are those of `python -m cdviz.experiments`.",
        add_help=False,
    )
    # Every option is forwarded to cdviz.experiments.main (see main() below).
    parser.set_defaults(func=_cmd_experiments, options=[])


def _cmd_experiments(args: argparse.Namespace) -> int:
    from cdviz.experiments import main as experiments_main

    options = list(args.options)
    if not any(o in ("--out", "-h", "--help") or o.startswith("--out=") for o in options):
        options = ["--out", "experiments", *options]
    return experiments_main(options)


# --------------------------------------------------------------------------- gap


def _add_gap(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "gap",
        help="compare the two-stage result with the grid references (exact MCR, MCD)",
        description="For each world: the two-stage result, the reference result, the gap "
        "(ours - ref) / ref between verified plans and both times. A world or a side that "
        "fails gives its row an error; the table is still printed (exit code 1).",
    )
    parser.add_argument("worlds", nargs="+", metavar="WORLD", help=_world_help())
    parser.add_argument(
        "--resolution",
        type=float,
        default=None,
        help="grid resolution [m] (default: the finest grid within the references' size "
        "budget, per world; the table says which)",
    )
    parser.add_argument(
        "--time-limit",
        type=float,
        default=None,
        help="per reference search, grid build included [s] (default 8)",
    )
    parser.add_argument("--json", metavar="OUT.json", help="also write the rows as JSON")
    parser.set_defaults(func=_cmd_gap)


def _cmd_gap(args: argparse.Namespace) -> int:
    import json
    from pathlib import Path

    from cdviz.compare import REFERENCE_TIME_LIMIT, gap_report, gap_table

    limit = REFERENCE_TIME_LIMIT if args.time_limit is None else args.time_limit
    reports: list[dict] = []
    for argument in args.worlds:
        try:
            world = load_world(argument)
            reports.append(gap_report(world, resolution=args.resolution, time_limit=limit))
        except CdvizError as error:  # one bad world is that row's error, not the table's
            reports.append({"world": argument, "error": str(error)})
    print(gap_table(reports))
    if args.json:
        Path(args.json).write_text(json.dumps(reports, indent=2, default=str) + "\n")
    failed = any(
        "error" in r
        or any("error" in r[o][side] for o in ("mcr", "mcd") for side in ("ours", "reference"))
        for r in reports
    )
    return EXIT_FAILURE if failed else EXIT_OK


# --------------------------------------------------------------------------- main


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every subcommand registered."""
    parser = argparse.ArgumentParser(
        prog="cdviz",
        description="Constraint displacement motion planning (MCD / MCR): plan a path "
        "through movable obstacles, then displace the fewest / least.",
    )
    parser.add_argument("--version", action="version", version=f"cdviz {__version__}")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    _add_validate(subparsers)
    _add_info(subparsers)
    _add_solve(subparsers)
    _add_serve(subparsers)
    _add_render(subparsers)
    _add_experiments(subparsers)
    _add_gap(subparsers)
    _add_study_commands(subparsers)
    return parser


def _add_study_commands(subparsers: argparse._SubParsersAction) -> None:
    """`generate` and `batch` keep their parsers in their own modules (issue 13)."""
    from cdviz import generate
    from cdviz.batch import cli as batch_cli

    generate.add_parser(subparsers)
    batch_cli.add_parser(subparsers)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the ``cdviz`` command line; returns the exit code."""
    parser = build_parser()
    args, extra = parser.parse_known_args(argv)
    if args.command == "experiments":
        args.options = extra
    elif extra:
        parser.error(f"unrecognized arguments: {' '.join(extra)}")
    try:
        status: int = args.func(args)
    except WorldError as error:
        _error(error)
        return EXIT_BAD_INPUT
    except CdvizError as error:
        _error(error)
        return EXIT_FAILURE
    except KeyboardInterrupt:
        _error("interrupted")
        return 130
    return status


if __name__ == "__main__":
    sys.exit(main())
