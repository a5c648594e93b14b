"""``cdviz solve WORLD``: plan on a world, print a summary, optionally write the plan.

The parser and what it hands to the planners live here; what is printed lives in
:mod:`cdviz.commands.solve_output`. The planners are imported when a solve starts,
so that parsing (and `cdviz validate`) does not load CasADi.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
from typing import TYPE_CHECKING

from cdviz.commands.console import EXIT_FAILURE, EXIT_OK, error, print_rows, world_help
from cdviz.commands.solve_output import (
    improvement_printer,
    overlap_rows,
    plan_rows,
    progress_printer,
)
from cdviz.errors import WorldError
from cdviz.world import PlannerSettings, World, load_world

if TYPE_CHECKING:
    from cdviz.plan import Plan

TWO_STAGE_OBJECTIVES = ("mcd", "mcr", "shortest")
STRATEGIES = ("best", "paper", "two-stage", "mcr-route")
"""``--strategy`` values (:data:`cdviz.planner.STRATEGIES`; not imported: it loads CasADi)."""
DEFAULT_TIME_BUDGET_S = 1.8
"""``--time-budget`` default shown in the help (:data:`cdviz.planner.DEFAULT_TIME_BUDGET`)."""
REFERENCE_OBJECTIVES = ("mcr-exact", "mcd-reference")


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    """Register ``cdviz solve``."""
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
    parser.add_argument("world", metavar="WORLD", help=world_help())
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
        "--resolution",
        type=float,
        default=None,
        metavar="M",
        help="grid resolution of the references mcr-exact and mcd-reference [m] (default: "
        "the finest grid that keeps the search to seconds on this world, see cdviz gap)",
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
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """``cdviz solve``: 0 for a verified plan, 1 for none or an unverified one.

    Raises:
        WorldError: an invalid world or flag (the entry point exits 2).
    """
    _check_strategy_flags(args)
    world = load_world(args.world)
    settings = planner_settings(world, args)
    if args.stage == "overlap":
        return _solve_overlap_only(world, settings, args)
    plan = _run_planner(world, settings, args)
    print_rows(plan_rows(plan, world))
    if args.output:
        from cdviz.plan import save_plan

        save_plan(plan, args.output)
        print(f"plan written to {args.output}")
    if plan.verified:
        return EXIT_OK
    for problem in plan.problems:
        error(problem)
    return EXIT_FAILURE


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
    except WorldError as problem:
        flag = f"--{problem.field.lower().replace('_', '')}"
        raise WorldError(flag, "", problem.value, problem.allowed) from None
    return settings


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


def _run_planner(world: World, settings: PlannerSettings, args: argparse.Namespace) -> Plan:
    progress = progress_printer(sys.stderr.isatty())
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
    from cdviz.search_process import start

    # The planner's search process spends about a second importing: started before this
    # process imports the planner, the two overlap, instead of that second eating the
    # start of the time budget (where the routes that come in last were missed).
    start()
    from cdviz.planner import DEFAULT_TIME_BUDGET, solve

    budget = args.time_budget if args.time_budget is not None else DEFAULT_TIME_BUDGET
    plan = solve(
        world,
        settings,
        time_budget=budget,
        progress=progress,
        on_improved=improvement_printer(world),
    )
    if args.verbose:
        for candidate in plan.metrics.extras.get("candidates", ()) or ():
            print(f"candidate: {candidate}", file=sys.stderr)
    return plan


def _solve_overlap_only(world: World, settings: PlannerSettings, args: argparse.Namespace) -> int:
    from cdviz.overlap import run_overlap_stage

    result = run_overlap_stage(world, settings, verbose=args.verbose)
    print_rows(overlap_rows(world, settings, result))
    if args.output:
        import json
        from pathlib import Path

        Path(args.output).write_text(json.dumps(result.to_dict(), indent=2) + "\n")
        print(f"overlap result written to {args.output}")
    return EXIT_OK if result.reached_goal else EXIT_FAILURE
