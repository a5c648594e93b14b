"""Building the overlap NLP's solver once and keeping it: gcc code generation, the
on-disk library cache and the in-process :class:`SolverCache`.

When ``NlpSolver.compile`` is set the NLP's functions are compiled with gcc into a
shared library under the cache directory (``$XDG_CACHE_HOME/cdviz`` or
``~/.cache/cdviz``), keyed by a hash of the :class:`SolverStructure`, the casadi
version and the formulation's source; loading it back takes milliseconds. The
in-process cache is an object: library callers share :data:`DEFAULT_CACHE`, an
editor holds its own and warms it at start-up (:meth:`SolverCache.prepare`).
"""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
import subprocess
import tempfile
import threading
import time
import warnings
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import casadi as cs

from cdviz.overlap.nlp import (
    CASADI_VERSION,
    NlpProblem,
    SolverStructure,
    build_problem,
    library_functions,
    structure_for,
)
from cdviz.overlap.options import OverlapOptions
from cdviz.world import Objective, PlannerSettings, World

CACHE_ENTRIES = 192
"""Compiled solvers kept on disk (about 0.85 MB each, so at most about 160 MB); older
ones are deleted. With 48 the test suite alone (94 structures: robot shapes x models x
horizons x steering) evicted what it needed next and recompiled it on every run: 608-674
s on a clean clone against 458 s with everything cached."""

# Which translation unit each function goes to, and its optimisation level: the
# per-iteration functions get -O1; nlp_grad (only there so the library is complete,
# fatrop does not call it per iteration) -O0. The units compile in parallel.
_UNITS = (
    ("-O1", ("nlp_hess_l",)),
    ("-O1", ("nlp_jac_g", "nlp_grad_f", "nlp_f", "nlp_g", "nlp")),
    ("-O0", ("nlp_grad",)),
)


def fallback_structure(structure: SolverStructure) -> SolverStructure:
    """The IPOPT solver that retries a failed fatrop call (``NlpSolver.fallback``): the
    same NLP, three times the iterations (IPOPT needs more than fatrop from a cold
    start: 68-150 at step 0 of the worlds that need it)."""
    return dataclasses.replace(structure, solver="ipopt", max_iter=3 * structure.max_iter)


class StopCheck(cs.Callback):
    """IPOPT's iteration callback: it asks the running call's ``stop()`` after every
    iteration and ends the call when it says so (IPOPT's ``User_Requested_Stop``).

    Why: a call is capped by ``max_wall_time`` (5 s), far past a planner's budget. A
    fatrop step that failed near the deadline was retried with IPOPT for 124
    iterations (0.45-0.84 s on world19, MCR), and the planner returned that much past
    its budget. fatrop ignores iteration callbacks; its 100 iterations are its cap."""

    def __init__(self, n_w: int, n_g: int):
        cs.Callback.__init__(self)
        self.n_w, self.n_g = n_w, n_g
        self.stop: Callable[[], bool] | None = None
        self.construct("cdviz_stop_check", {})

    def get_n_in(self) -> int:
        return int(cs.nlpsol_n_out())

    def get_n_out(self) -> int:
        return 1

    def get_name_in(self, i: int) -> str:
        return str(cs.nlpsol_out(i))

    def get_name_out(self, i: int) -> str:
        return "ret"

    def get_sparsity_in(self, i: int) -> cs.Sparsity:
        name = cs.nlpsol_out(i)
        if name == "f":
            return cs.Sparsity.scalar()
        if name in ("x", "lam_x"):
            return cs.Sparsity.dense(self.n_w)
        if name in ("g", "lam_g"):
            return cs.Sparsity.dense(self.n_g)
        return cs.Sparsity(0, 0)  # p, lam_p: not passed

    def eval(self, arg: Sequence[Any]) -> list[int]:
        stop = self.stop
        return [1 if stop is not None and stop() else 0]


class OverlapSolver:
    """A built (or loaded) NLP solver for one :class:`SolverStructure`, reused across runs.

    Attributes:
        structure: what the NLP was built for.
        problem: the symbolic NLP, its bounds and sizes.
        solver: the casadi ``nlpsol`` function.
        lock: held by a run; one solver object is not re-entrant.
        compiled: whether ``solver`` runs gcc-compiled code.
        library: the shared library it was loaded from, if compiled.
        verbose: whether the solver prints its iteration log.
        build_s: time building or loading it [s].
        stop_check: IPOPT's iteration callback (None for fatrop); see :meth:`stopping`.
    """

    def __init__(self, structure: SolverStructure, options: OverlapOptions, verbose: bool = False):
        self.structure = structure
        self.lock = threading.Lock()
        self.compiled = False
        self.library: Path | None = None
        self.verbose = verbose
        t0 = time.perf_counter()
        self.problem: NlpProblem = build_problem(structure)
        self.stop_check = (
            StopCheck(self.problem.n_w, self.problem.n_g) if structure.solver == "ipopt" else None
        )
        self.solver = self._make_solver(options, verbose)
        self.build_s = time.perf_counter() - t0

    @contextmanager
    def stopping(self, stop: Callable[[], bool] | None) -> Iterator[None]:
        """Calls of ``solver`` inside end early once ``stop()`` is true (IPOPT: after
        the iteration under way; fatrop: at its iteration cap)."""
        if self.stop_check is None:
            yield
            return
        self.stop_check.stop = stop
        try:
            yield
        finally:
            self.stop_check.stop = None

    def _make_solver(self, options: OverlapOptions, verbose: bool) -> cs.Function:
        s = self.structure
        opts = solver_options(self.problem, verbose)
        if self.stop_check is not None:
            # Not part of the library's key: the compiled functions are the same.
            opts["iteration_callback"] = self.stop_check
        uncompiled = {**opts, "expand": True}
        if not options.nlp.compile or shutil.which("gcc") is None:
            return cs.nlpsol("cdviz_overlap", s.solver, self.problem.nlp, uncompiled)
        directory = cache_dir(options) / "overlap"
        key = s.key()
        library = directory / f"{key}.so"
        meta = directory / f"{key}.json"
        expected = {"key": key, "structure": dataclasses.asdict(s), "casadi": CASADI_VERSION}
        if library.is_file() and meta.is_file():
            try:
                if json.loads(meta.read_text()) == json.loads(json.dumps(expected)):
                    solver = cs.nlpsol("cdviz_overlap", s.solver, str(library), opts)
                    os.utime(library)  # recently used: pruning keeps it
                    self.compiled = True
                    self.library = library
                    return solver
            except (OSError, ValueError, RuntimeError):
                pass  # a broken cache entry is rebuilt below
        try:
            directory.mkdir(parents=True, exist_ok=True)
            with tempfile.TemporaryDirectory(dir=directory) as tmp:
                built = Path(tmp) / "lib.so"
                compile_library(library_functions(self.problem), Path(tmp), built)
                os.replace(built, library)
                meta_tmp = Path(tmp) / "meta.json"
                meta_tmp.write_text(json.dumps(expected, sort_keys=True))
                os.replace(meta_tmp, meta)
        except (OSError, subprocess.CalledProcessError) as error:
            # An unwritable cache or a failing compiler costs speed, not the solve.
            warnings.warn(
                f"cdviz: could not compile the overlap solver in {directory} ({error}); "
                "using the uncompiled solver",
                RuntimeWarning,
                stacklevel=2,
            )
            return cs.nlpsol("cdviz_overlap", s.solver, self.problem.nlp, uncompiled)
        prune_cache(directory, keep=CACHE_ENTRIES)
        self.compiled = True
        self.library = library
        return cs.nlpsol("cdviz_overlap", s.solver, str(library), opts)


def solver_options(problem: NlpProblem, verbose: bool) -> dict[str, Any]:
    """nlpsol options: quiet, or the solver's own iteration log when ``verbose``; every
    call capped by ``max_iter`` iterations and, for IPOPT, ``max_wall_time`` [s] of
    wall and of CPU time (fatrop 1.1.8 has no time option: its cap is ``max_iter``)."""
    s = problem.structure
    if s.solver == "fatrop":
        return {
            "structure_detection": "auto",
            "equality": problem.equality,
            "print_time": verbose,
            "fatrop": {
                "print_level": 10 if verbose else 0,
                "max_iter": s.max_iter,
                "tol": s.tol,
                "mu_init": 1e-3,
            },
        }
    if s.solver == "ipopt":
        return {
            "print_time": verbose,
            "ipopt": {
                "print_level": 5 if verbose else 0,
                "sb": "yes",
                "max_iter": s.max_iter,
                "tol": s.tol,
                "max_wall_time": s.max_wall_time,
                "max_cpu_time": s.max_wall_time,
                "mu_init": 1e-3,
                "warm_start_init_point": "yes",
                "linear_solver": "mumps",
            },
        }
    raise ValueError(f"unknown overlap solver {s.solver!r}; allowed: fatrop, ipopt")


def compile_library(functions: list[cs.Function], tmp: Path, target: Path) -> None:
    """Generate C for the functions and build one shared library with gcc."""
    by_name = {f.name(): f for f in functions}
    jobs = []
    objects = []
    for k, (level, names) in enumerate(_UNITS):
        generator = cs.CodeGenerator(f"unit{k}.c", {"with_header": False})
        for name in names:
            generator.add(by_name.pop(name))
        generator.generate(str(tmp) + os.sep)
        obj = tmp / f"unit{k}.o"
        objects.append(str(obj))
        command = ["gcc", level, "-fPIC", "-c", str(tmp / f"unit{k}.c"), "-o", str(obj)]
        jobs.append(
            subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        )
    if by_name:
        raise AssertionError(f"functions without a unit: {sorted(by_name)}")
    for job in jobs:
        _, err = job.communicate()
        if job.returncode != 0:
            raise subprocess.CalledProcessError(job.returncode, job.args, stderr=err)
    subprocess.run(
        ["gcc", "-shared", *objects, "-o", str(target), "-lm"], check=True, capture_output=True
    )


def prune_cache(directory: Path, keep: int) -> None:
    """Delete all but the ``keep`` most recently written or loaded libraries (and their
    metadata)."""
    libraries = sorted(directory.glob("*.so"), key=lambda p: p.stat().st_mtime, reverse=True)
    for old in libraries[keep:]:
        for path in (old, old.with_suffix(".json")):
            try:
                path.unlink()
            except OSError:
                pass  # another process got there first


def cache_dir(options: OverlapOptions | None = None) -> Path:
    """Where compiled solvers are cached: ``options.nlp.cache_dir``, else the user's cache."""
    if options is not None and options.nlp.cache_dir is not None:
        return Path(options.nlp.cache_dir)
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "cdviz"


class SolverCache:
    """Solvers built in this process, one per (structure, compiled, cache dir, verbose).

    Thread-safe: two threads asking for the same structure get one solver, built once.
    The compiled libraries on disk are shared by every cache (and process).

    Attributes:
        builds: solvers this cache built or loaded from disk (a cache hit adds none).
    """

    def __init__(self) -> None:
        self._solvers: dict[tuple[SolverStructure, bool, str, bool], OverlapSolver] = {}
        self._lock = threading.Lock()
        self.builds = 0

    def __len__(self) -> int:
        return len(self._solvers)

    def get(
        self,
        structure: SolverStructure,
        options: OverlapOptions | None = None,
        verbose: bool = False,
    ) -> tuple[OverlapSolver, bool]:
        """The solver for a structure, building (or loading) it on first use.

        Args:
            structure: what the NLP is built for (:func:`structure_for`).
            options: where and whether to compile (``options.nlp``).
            verbose: a solver that prints its iteration log (cached separately).

        Returns:
            The solver and whether this call built (or loaded) it.
        """
        options = options or OverlapOptions()
        where = str(cache_dir(options)) if options.nlp.compile else ""
        key = (structure, bool(options.nlp.compile), where, bool(verbose))
        with self._lock:
            solver = self._solvers.get(key)
            if solver is not None:
                return solver, False
            solver = OverlapSolver(structure, options, verbose)
            self._solvers[key] = solver
            self.builds += 1
            return solver, True

    def prepare(
        self,
        world: World,
        settings: PlannerSettings | None = None,
        options: OverlapOptions | None = None,
        *,
        objectives: Sequence[Objective] | None = None,
    ) -> OverlapSolver:
        """Build or load the solvers this world needs, so a later run starts warm (with
        fatrop, the IPOPT fallback too).

        Args:
            world: the world (its robot, horizon and which obstacle kinds it has matter).
            settings: default ``world.planner``.
            options: solver knobs.
            objectives: also prepare these objectives (e.g. all of ``OBJECTIVES`` at an
                editor's start-up); default only ``settings.objective``.

        Returns:
            The solver for ``settings.objective``.
        """
        settings = settings or world.planner
        for objective in objectives or ():
            if objective != settings.objective:
                other = dataclasses.replace(settings, objective=objective)
                self._prepare(structure_for(world, other, options), options)
        return self._prepare(structure_for(world, settings, options), options)

    def _prepare(self, structure: SolverStructure, options: OverlapOptions | None) -> OverlapSolver:
        """The structure's solver and, for fatrop, the IPOPT one that retries its failed
        calls: built in a run, that one took 5 s (a compile) in the middle of an MPC
        step, which no budget or cancel could cut short."""
        solver, _ = self.get(structure, options)
        if structure.solver == "fatrop" and (options or OverlapOptions()).nlp.fallback:
            self.get(fallback_structure(structure), options)
        return solver

    def clear(self) -> None:
        """Forget the solvers held (the on-disk cache stays; ``builds`` is kept)."""
        with self._lock:
            self._solvers.clear()


DEFAULT_CACHE = SolverCache()
"""The cache :func:`run_overlap_stage` uses when it is given none."""
