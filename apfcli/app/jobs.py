"""Many (scenario, planner) jobs: discovery, one execution path through joblib, deterministic results.

Workers receive plain data (the validated scenario as a dict and the planner spec) and return plain data
(metrics, timings, unmet expectations, the trajectory arrays and, when asked, the rendered plot bytes).
Only the parent process writes files and prints. The backend is joblib's `loky` process pool by default;
`dask` (the optional extra ``dask``: ``pip install -e '.[dask]'`` from the apf folder) runs the same jobs on a Dask cluster, local or remote.
Results come back in any order and are put back in job order, so every backend gives the same output.
"""

from __future__ import annotations

import hashlib
import os
import signal
import threading
import warnings
from collections.abc import Callable, Iterable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from apfcli import __version__
from apfcli.app.errors import Interrupted
from apfcli.scenario import PlannerSpec, Scenario, ScenarioError, load_scenario

BACKENDS = ("loky", "dask", "sequential")
# apf is installed from a checkout (it is not published on PyPI), so the extra is named by the folder.
DASK_INSTALL = "pip install -e '.[dask]' (or pip install '.[dask]') in the apf folder"


class MissingExtra(Exception):
    """An optional dependency that the chosen backend needs is not installed: the user's to install."""


def require_dask() -> None:
    """Fail early, before any run, when the dask backend cannot be used."""
    try:
        import dask.distributed  # noqa: F401
    except ImportError as error:
        raise MissingExtra(
            f"--backend dask needs the optional dask extra, which is not installed ({error}); "
            f"install it with {DASK_INSTALL}"
        ) from None


@dataclass(frozen=True)
class Job:
    """One simulation to run: plain data only, so that it pickles cheaply to any worker."""

    index: int
    source: str  # the scenario file, as found
    scenario: dict[str, Any]  # the validated scenario, as plain data
    scenario_hash: str
    planner: dict[str, Any]  # {"name": ..., "params": {...}}
    plot: bool = False
    straighten: bool | None = None  # None: the planner's default (on for boot-point)
    # Conditions demanded of every run (--require), true unless the scenario's own entry sets them.
    require: tuple[str, ...] = ()
    animate: bool = False  # run.gif, drawn by the parent: resume needs it in the folder too
    # The figures' layout (apfcli.plotting.figure_layout): the workers render path and time series with it.
    figure_width: str = "screen"
    figure_formats: tuple[str, ...] = ("png", "svg")
    # A repetition (docs/scenario-format.md, "Repetitions and noise"): number `repetition` of `repetitions`
    # under seed `seed`; None for the one deterministic run of a scenario without noise.
    seed: int | None = None
    repetition: int | None = None
    repetitions: int = 1

    @property
    def scenario_name(self) -> str:
        return self.scenario["name"]

    @property
    def planner_name(self) -> str:
        """What the run is called in tables and output folders: the entry's label, else the planner name."""
        return self.planner.get("label") or self.planner["name"]

    @property
    def planner_type(self) -> str:
        return self.planner["name"]


@dataclass(frozen=True)
class InvalidFile:
    source: str
    problems: list[str]


@dataclass
class JobPlan:
    jobs: list[Job] = field(default_factory=list)
    invalid: list[InvalidFile] = field(default_factory=list)


def scenario_hash(scenario: Scenario) -> str:
    """A hash of the validated scenario's content (comments and formatting of the file do not count)."""
    return hashlib.sha256(scenario.model_dump_json().encode()).hexdigest()[:16]


def discover(paths: Sequence[Path]) -> list[Path]:
    """Scenario files under the given paths: files as given, folders searched recursively for *.yaml/*.yml."""
    found: list[Path] = []
    for path in paths:
        if path.is_dir():
            found.extend(p for p in path.rglob("*") if p.suffix in (".yaml", ".yml") and p.is_file())
        else:
            found.append(path)
    unique = dict.fromkeys(sorted(found))  # sorted: the same jobs in the same order on every machine
    return list(unique)


def planner_specs_for(scenario: Scenario, selection: str) -> list[PlannerSpec]:
    """`scenario`: the file's planner; `all`: every registered planner; else a comma-separated list."""
    from apfcli.planners import planner_names

    if selection == "scenario":
        return [scenario.planner_spec]
    names = planner_names() if selection == "all" else [n.strip() for n in selection.split(",") if n.strip()]
    return [scenario.planner_spec_for(name) for name in names]


def job_for(
    index: int,
    source: str,
    scenario: Scenario,
    spec: PlannerSpec,
    plot: bool = False,
    straighten: bool | None = None,
    require: Sequence[str] = (),
    animate: bool = False,
    figure_width: str = "screen",
    figure_formats: Sequence[str] = ("png", "svg"),
    seed: int | None = None,
    repetition: int | None = None,
    repetitions: int = 1,
) -> Job:
    # The repetition count is how many runs are made, not what any of them computes: it stays out of the
    # job's scenario and of its hash (repetition i of seed S is the same run whatever N is).
    scenario = scenario.model_copy(update={"repeat": None}) if scenario.repeat is not None else scenario
    data = scenario.model_dump(mode="json")
    planner = {"name": spec.name, "params": dict(spec.params), "label": spec.label}
    return Job(
        index,
        source,
        data,
        scenario_hash(scenario),
        planner,
        plot,
        straighten,
        tuple(require),
        animate,
        figure_width,
        tuple(figure_formats),
        seed,
        repetition,
        repetitions,
    )


def repetition_count(scenario: Scenario, repeat: int | None) -> int:
    """How many times each planner runs on ``scenario``: ``repeat`` (--repeat) when given, else the file's."""
    return scenario.repetitions if repeat is None else repeat


class IdenticalRepetitionsWarning(UserWarning):
    """Repetitions of a scenario without noise: every one computes the same run."""


def jobs_for(
    first_index: int,
    source: str,
    scenario: Scenario,
    spec: PlannerSpec,
    plot: bool = False,
    straighten: bool | None = None,
    require: Sequence[str] = (),
    animate: bool = False,
    repeat: int | None = None,
    seed: int = 0,
    *,
    figure_width: str = "screen",
    figure_formats: Sequence[str] = ("png", "svg"),
) -> list[Job]:
    """The jobs of one scenario x planner: one, or one per repetition. Runs are repetitions (with a seed)
    when there are several or when the scenario has noise; else the one job is today's deterministic run."""
    count = repetition_count(scenario, repeat)
    if count > 1 and not scenario.noise_model.any:
        warnings.warn(
            f"{scenario.name} has no noise: its {count} repetitions are the same run (add a noise: section "
            "or e.g. --set noise.start=0.1; docs/scenario-format.md)",
            IdenticalRepetitionsWarning,
            stacklevel=2,
        )
    if count == 1 and not scenario.noise_model.any:
        args = (plot, straighten, require, animate, figure_width, figure_formats)
        return [job_for(first_index, source, scenario, spec, *args)]
    return [
        job_for(
            first_index + i,
            source,
            scenario,
            spec,
            plot,
            straighten,
            require,
            animate,
            figure_width,
            figure_formats,
            seed=seed,
            repetition=i,
            repetitions=count,
        )
        for i in range(count)
    ]


REPETITION_FOLDER = "rep-{:03d}"


def job_folder(out: Path, job: Job) -> Path:
    """Where a job's files go: OUT/<scenario>/<planner>/, and rep-000/, rep-001/, ... under it when the
    scenario x planner runs several repetitions."""
    from apfcli.outputs import run_folder

    folder = run_folder(out, job.scenario_name, job.planner_name)
    if job.repetitions > 1:
        folder = folder / REPETITION_FOLDER.format(job.repetition)
    return folder


# Conditions that --require can demand of every run: the boolean expectations, demanded true.
REQUIRABLE = ("reached", "collision_free")


def check_job_expectations(scenario: Scenario, job: Job, metrics: dict[str, Any]) -> tuple[list[Any], int]:
    """The unmet expectations of a finished job and how many conditions were checked (0: nothing was
    expected of this run, which is not the same as a run that met its expectations).

    The scenario's `expect` entries come first; each condition of ``job.require`` that they do not set
    is demanded true (a file that expects `reached: false`, a known trap, keeps its own verdict).
    """
    from apfcli.expectations import Failure, check_expectations

    failures = check_expectations(scenario, job.planner_type, metrics, job.planner.get("label"))
    expectation = scenario.expectation_for(job.planner_type, job.planner.get("label"))
    own = expectation.model_dump(exclude_none=True) if expectation is not None else {}
    added = [condition for condition in job.require if condition not in own]
    for condition in added:
        if metrics[condition] is not True:
            failures.append(Failure(condition, True, metrics[condition], "required by --require"))
    return failures, len(own) + len(added)


def plan_jobs(
    files: Sequence[Path],
    selection: str = "scenario",
    plot: bool = False,
    straighten: bool | None = None,
    require: Sequence[str] = (),
    summary_folder: str | None = None,
    overrides: Sequence[str] = (),
    animate: bool = False,
    figure_width: str = "screen",
    figure_formats: Sequence[str] = ("png", "svg"),
    repeat: int | None = None,
    seed: int = 0,
) -> JobPlan:
    """Load every file (collecting invalid ones) and make one job per (scenario, planner).

    A scenario named like ``summary_folder`` (the folder under OUT that the summaries go to) is refused
    as invalid: its run folders would be mixed with the summary files.
    """
    plan = JobPlan()
    seen_names: dict[str, str] = {}
    for path in files:
        try:
            scenario = load_scenario(path, overrides)
        except ScenarioError as error:
            plan.invalid.append(InvalidFile(str(path), [str(p) for p in error.problems]))
            continue
        if scenario.name == summary_folder:
            plan.invalid.append(
                InvalidFile(
                    str(path),
                    [
                        f"{path}: name: {scenario.name!r} is the name of the summary folder; rename the "
                        "scenario or give the summaries another folder with --name"
                    ],
                )
            )
            continue
        if scenario.name in seen_names:
            plan.invalid.append(
                InvalidFile(
                    str(path),
                    [
                        f"{path}: name: {scenario.name!r} is also the name of {seen_names[scenario.name]}; "
                        "their output folders would collide"
                    ],
                )
            )
            continue
        seen_names[scenario.name] = str(path)
        for spec in planner_specs_for(scenario, selection):
            plan.jobs.extend(
                jobs_for(
                    len(plan.jobs),
                    str(path),
                    scenario,
                    spec,
                    plot,
                    straighten,
                    require,
                    animate,
                    repeat,
                    seed,
                    figure_width=figure_width,
                    figure_formats=figure_formats,
                )
            )
    return plan


def write_result(
    out: Path,
    job: Job,
    result: dict[str, Any],
    extra: dict[str, Callable[[Path], None]] | None = None,
    before_commit: Callable[[], None] | None = None,
) -> Path:
    """Write one finished job's files into OUT/<scenario>/<planner>/ (in the parent process), metrics.json
    last (see outputs.write_run); ``extra`` files (e.g. run.gif) are written before it."""
    from apfcli.outputs import write_polyline_csv, write_run
    from apfcli.straighten import STRAIGHTENED_FILE

    folder = job_folder(out, job)
    run = run_from_plain(scene_of(job, result), result["run"])
    files = dict(extra or {})
    if result.get("straightened") is not None:
        points = result["straightened"]
        files = {STRAIGHTENED_FILE: lambda path: write_polyline_csv(path, points), **files}
    write_run(
        folder,
        run,
        result["metrics"],
        result["timing"],
        result["plots"],
        files,
        before_commit,
        figures=result.get("figures"),
    )
    return folder


def expected_files(job: Job) -> list[str]:
    """Every file a finished run of ``job`` leaves in its folder (metrics.json, written last, included)."""
    from apfcli.outputs import DISCS_FILE
    from apfcli.planners import load_planner_class
    from apfcli.straighten import STRAIGHTENED_FILE

    names = ["trajectory.csv", "timing.json", "metrics.json"]
    if any(obstacle.get("type") == "moving_disc" for obstacle in job.scenario.get("obstacles", [])):
        names.append(DISCS_FILE)
    if job.plot:  # every chosen format of every figure (a newly asked format makes the run incomplete)
        names += [f"{stem}.{fmt}" for stem in ("path", "timeseries") for fmt in job.figure_formats]
    default = load_planner_class(job.planner_type).straighten_by_default
    if job.straighten if job.straighten is not None else default:
        names.append(STRAIGHTENED_FILE)
    if job.animate:
        names.append("run.gif")
    return names


def previous_result(out: Path, job: Job) -> dict[str, Any] | None:
    """The result of an earlier run of this very job (same scenario hash and parameters), if complete.

    Used by ``--resume``; the trajectory is not reloaded, so a resumed result has no "run" entry.
    """
    import json

    from apfcli.planners import load_planner_class

    folder = job_folder(out, job)
    # Every file this job writes must be there (an interrupted write leaves some out, metrics.json first).
    if not all((folder / name).is_file() for name in expected_files(job)):
        return None
    try:
        metrics = json.loads((folder / "metrics.json").read_text())
        timing = json.loads((folder / "timing.json").read_text())
    except (OSError, ValueError):
        return None
    if not isinstance(metrics, dict) or not isinstance(timing, dict):
        return None
    planner_class = load_planner_class(job.planner_type)
    params = planner_class.Params.model_validate(job.planner["params"])
    same_params = metrics.get("planner_params") == params.model_dump(mode="json")
    same_version = metrics.get("apf_version") == __version__
    if metrics.get("scenario_hash") != job.scenario_hash or not same_params or not same_version:
        return None
    if (metrics.get("seed"), metrics.get("repetition")) != (job.seed, job.repetition):
        return None
    straighten = job.straighten if job.straighten is not None else planner_class.straighten_by_default
    if straighten != ("path_length_straightened" in metrics):
        return None
    failures, checked = check_job_expectations(Scenario.model_validate(job.scenario), job, metrics)
    return {
        "index": job.index,
        "metrics": metrics,
        "timing": timing,
        "failures": [asdict(f) for f in failures],
        "expectations_checked": checked,
        "run": None,
        "plots": None,
        "resumed": True,
    }


# ---------------------------------------------------------------------------------------------------------
# The worker side


def execute(job: Job, progress: Callable[[float, float], None] | None = None) -> dict[str, Any]:
    """Run one job and return plain results (in a worker process, or in the parent when sequential)."""
    from apfcli.sim import simulate

    if job.seed is not None:
        return execute_repetitions([job], progress)[0]
    run = simulate(Scenario.model_validate(job.scenario), PlannerSpec(**job.planner), progress=progress)
    return _result(job, run)


def execute_repetitions(
    jobs: Sequence[Job], progress: Callable[[float, float], None] | None = None
) -> list[dict[str, Any]]:
    """Repetitions of one scenario x planner (jobs that :func:`lockstep_groups` put together) in one
    lockstep batch; their results in job order, each what its job gives alone."""
    from apfcli.app.repetitions import prepare, simulate_repetitions

    first = jobs[0]
    scenario = Scenario.model_validate(first.scenario)
    repetitions = [prepare(scenario, job.seed, job.repetition) for job in jobs]
    runs = simulate_repetitions(scenario, PlannerSpec(**first.planner), repetitions, progress)
    return [
        _result(job, run, repetition_metrics(r)) for job, run, r in zip(jobs, runs, repetitions, strict=True)
    ]


def _result(job: Job, run, extra_metrics: dict[str, Any] | None = None) -> dict[str, Any]:
    """The plain result of a finished run of ``job``: metrics (with ``extra_metrics``), timings,
    unmet expectations, the arrays, and the plots when asked."""
    from apfcli.metrics import compute_metrics, reference_path, timing_metrics
    from apfcli.planners import load_planner_class

    scenario = Scenario.model_validate(job.scenario)
    scene = run.scenario if job.seed is not None else None  # a repetition's own scene
    reference = reference_path(run.scenario)
    metrics = compute_metrics(run, reference)
    metrics["scenario_hash"] = job.scenario_hash
    metrics["apf_version"] = __version__
    metrics.update(extra_metrics or {})
    straightened = None
    default = load_planner_class(job.planner_type).straighten_by_default
    if job.straighten if job.straighten is not None else default:
        from apfcli.straighten import straighten_run, straightening_metrics

        straight = straighten_run(run)
        straightened = straight.points
        metrics.update(straightening_metrics(straight, metrics["path_length"]))
    failures, checked = check_job_expectations(scenario, job, metrics)
    result: dict[str, Any] = {
        "index": job.index,
        "metrics": metrics,
        "timing": timing_metrics(run),
        "failures": [asdict(f) for f in failures],
        "expectations_checked": checked,
        "run": run_to_plain(run),
        "plots": None,
        "straightened": straightened,
        "scene": None if scene is None else scene.model_dump(mode="json"),
    }
    if job.plot:
        from apfcli.plotting import figure_bytes, figure_layout, render_path, timeseries_figure

        with figure_layout(job.figure_width, job.figure_formats):
            result["plots"] = render_path(run, metrics, reference.points, straightened)
            result["figures"] = {"timeseries": figure_bytes(timeseries_figure(run))}
    return result


def repetition_metrics(repetition) -> dict[str, Any]:
    """What metrics.json says of a repetition (docs/metrics.md, "Repetitions")."""
    import math

    return {
        "seed": repetition.seed,
        "repetition": repetition.index,
        "start": [float(repetition.start[0]), float(repetition.start[1])],
        "start_heading_deg": math.degrees(repetition.heading),
    }


def lockstep_groups(jobs: Sequence[Job], workers: int = 1) -> list[list[Job]]:
    """The jobs in runs of consecutive repetitions that can share one lockstep batch (the same scenario,
    planner, seed and outputs, discs not perturbed), each run cut into at most ``workers`` pieces so that
    every worker gets some; every other job alone. Job order is kept."""
    import math

    def key(job: Job):
        if job.seed is None or Scenario.model_validate(job.scenario).noise_model.moves_discs:
            return None
        options = (job.plot, job.straighten, job.require, job.animate, job.repetitions)
        return (job.scenario_hash, repr(job.planner), job.seed, options)

    runs: list[list[Job]] = []
    previous = object()
    for job in jobs:
        current = key(job)
        if current is not None and current == previous:
            runs[-1].append(job)
        else:
            runs.append([job])
        previous = current
    groups: list[list[Job]] = []
    for run in runs:
        size = max(1, math.ceil(len(run) / max(workers, 1)))
        groups.extend(run[first : first + size] for first in range(0, len(run), size))
    return groups


def execute_group(jobs: Sequence[Job]) -> list[dict[str, Any]]:
    """A group of :func:`lockstep_groups`: a batch of repetitions, or one job."""
    if len(jobs) == 1:
        return [execute(jobs[0])]
    return execute_repetitions(jobs)


def scene_of(job: Job, result: dict[str, Any]) -> Scenario:
    """The scene a result was run in: a repetition's own (perturbed discs, drawn start), else the job's."""
    scene = result.get("scene")
    return Scenario.model_validate(scene if scene is not None else job.scenario)


def execute_in_worker(jobs: Sequence[Job]) -> list[dict[str, Any]]:
    """``execute_group`` in a worker process, which leaves Ctrl-C to the parent: a terminal sends SIGINT
    to the whole process group, and the parent stops the workers itself (a worker's KeyboardInterrupt
    would only print a traceback)."""
    if threading.current_thread() is threading.main_thread():  # dask runs tasks in threads
        signal.signal(signal.SIGINT, signal.SIG_IGN)
    # the workers already share the cores: potential-flow's panel kernels run one thread each (the same
    # numbers on any number of threads: apfcli/flow/panel_tree.py kernel_threads)
    os.environ["APF_KERNEL_THREADS"] = "1"
    return execute_group(jobs)


def run_to_plain(run) -> dict[str, Any]:
    """The arrays of a Run, without the scenario (which the parent already has)."""
    return {
        "planner_name": run.planner_name,
        "planner_type": run.planner_type,
        "planner_params": run.planner_params,
        "status": run.status,
        "t": run.t,
        "x": run.x,
        "y": run.y,
        "heading": run.heading,
        "speed": run.speed,
        "target": run.target,
        "mode": run.mode,
        "clearance": run.clearance,
        "swept_static": run.swept_static,
        "swept_moving": run.swept_moving,
        "targets_reached": run.targets_reached,
        "collision": None if run.collision is None else vars(run.collision),
        "planner_time": run.planner_time,
        "sim_time": run.sim_time,
        "wall_time": run.wall_time,
        "escape_modes": sorted(run.escape_modes),
        "readings": run.readings,
        "reading_names": list(run.reading_names),
        "commanded": run.commanded,
        "arrivals": run.arrivals,
        "discs": run.discs,
    }


def load_run(job: Job, folder: Path, metrics: dict[str, Any]):
    """A Run rebuilt from an earlier run's trajectory.csv and metrics.json (for the figures of a resumed
    compare). Positions carry the file's 6 decimals; per-step clearances and costs are not kept."""
    import numpy as np

    from apfcli.sim import Collision, Run

    with (folder / "trajectory.csv").open(encoding="utf-8") as f:
        header = f.readline().strip().split(",")
        rows = [line.rstrip("\n").split(",") for line in f if line.strip()]
    column = {name: k for k, name in enumerate(header)}

    def numbers(name: str) -> np.ndarray:
        return np.array([float(row[column[name]]) for row in rows])

    collision = metrics.get("collision")
    return Run(
        scenario=Scenario.model_validate(job.scenario),
        planner_name=metrics["planner"],
        planner_params=metrics["planner_params"],
        status=metrics["status"],
        t=numbers("t"),
        x=numbers("x"),
        y=numbers("y"),
        heading=np.radians(numbers("heading_deg")),
        speed=numbers("speed"),
        target=numbers("target").astype(int),
        mode=[row[column["mode"]] for row in rows],
        clearance=numbers("clearance"),
        swept_static=np.array([]),
        swept_moving=np.array([]),
        targets_reached=metrics["targets_reached"],
        collision=None
        if not collision
        else Collision(collision["t"], (collision["x"], collision["y"]), collision["obstacle"]),
        planner_time=0.0,
        sim_time=0.0,
        wall_time=0.0,
        escape_modes=frozenset(),
        planner_type=metrics.get("planner_type", job.planner_type),
    )


def run_from_plain(scenario: Scenario, data: dict[str, Any]):
    from apfcli.sim import Collision, Run

    values = dict(data)
    values["collision"] = None if data["collision"] is None else Collision(**data["collision"])
    values["escape_modes"] = frozenset(data["escape_modes"])
    values["reading_names"] = tuple(data["reading_names"])
    return Run(scenario=scenario, **values)


# ---------------------------------------------------------------------------------------------------------
# Execution


class _StopSignals:
    """Ctrl-C and SIGTERM in the parent while jobs run.

    The first signal stops the batch: KeyboardInterrupt is raised, but never inside the recording of a
    finished run (files, database row), which completes first. Later signals are ignored while the workers
    are stopped: a second Ctrl-C must not break joblib's clean-up (and print its traceback).
    """

    def __init__(self) -> None:
        self.received: list[int] = []
        self.recording = False
        self.pending = False

    def handler(self, signum: int, frame: Any) -> None:
        self.received.append(signum)
        if len(self.received) > 1:
            return  # already stopping
        if self.recording:
            self.pending = True
            return
        raise KeyboardInterrupt

    @contextmanager
    def recording_section(self) -> Iterator[None]:
        self.recording = True
        try:
            yield
        finally:
            self.recording = False
        if self.pending:
            self.pending = False
            raise KeyboardInterrupt


_active_signals: _StopSignals | None = None


@contextmanager
def stop_signals(ignore_once_stopped: bool = False) -> Iterator[_StopSignals]:
    """SIGINT and SIGTERM handled by one _StopSignals (so both stop the workers the same way) for the whole
    block; KeyboardInterrupt leaves it as Interrupted, naming the first signal.

    Nested blocks share the outermost handler: a workflow wraps its runs and its summaries in one block, so
    that a second Ctrl-C while the summaries of an interrupted batch are written is ignored too. Outside the
    main thread (where Python cannot install handlers) the block only converts KeyboardInterrupt.

    ``ignore_once_stopped`` (for a command that exits right after): when a signal stopped the block, keep
    ignoring SIGINT and SIGTERM after it instead of restoring the previous handlers, so that a second
    Ctrl-C cannot kill the process while it reports and exits.
    """
    global _active_signals
    outer = _active_signals
    if outer is not None or threading.current_thread() is not threading.main_thread():
        signals = outer or _StopSignals()
        try:
            yield signals
        except KeyboardInterrupt:
            raise Interrupted(signals.received[0] if signals.received else signal.SIGINT) from None
        return
    signals = _StopSignals()
    previous = {number: signal.signal(number, signals.handler) for number in (signal.SIGINT, signal.SIGTERM)}
    _active_signals = signals
    try:
        yield signals
    except KeyboardInterrupt:
        raise Interrupted(signals.received[0] if signals.received else signal.SIGINT) from None
    finally:
        _active_signals = None
        for number, handler in previous.items():
            stopping = ignore_once_stopped and signals.received
            signal.signal(number, signal.SIG_IGN if stopping else handler)


def default_workers() -> int:
    return os.cpu_count() or 1


def run_jobs(
    jobs: Sequence[Job],
    *,
    n_jobs: int | None = None,
    backend: str = "loky",
    scheduler: str | None = None,
    on_result: Callable[[Job, dict[str, Any]], None] | None = None,
) -> list[dict[str, Any]]:
    """Execute jobs and return their results in job order, whatever order they finish in.

    ``on_result`` is called in the parent as each job finishes (to write its files and advance a progress
    bar), so an interruption keeps everything finished so far. Raises Interrupted on Ctrl-C or SIGTERM,
    after the workers have been stopped.
    """
    if backend not in BACKENDS:
        raise ValueError(f"unknown backend {backend!r}; use one of {', '.join(BACKENDS)}")
    by_index = {job.index: job for job in jobs}
    results: dict[int, dict[str, Any]] = {}
    with stop_signals() as signals, warnings.catch_warnings():
        # joblib warns, when stopped early, that the tasks in flight were abandoned: that is the point.
        warnings.filterwarnings(
            "ignore", message=".*tasks which were still being processed", category=UserWarning
        )
        finished = iter(_results(jobs, n_jobs, backend, scheduler))
        try:
            for result in finished:
                results[result["index"]] = result
                if on_result is not None:
                    with signals.recording_section():
                        on_result(by_index[result["index"]], result)
        finally:
            # Stop the workers now, while further signals are still ignored (not when the generator is
            # garbage-collected, outside this handler, where a second Ctrl-C would print a traceback).
            close = getattr(finished, "close", None)
            if close is not None:
                close()
    return [results[job.index] for job in jobs]


def _results(jobs: Sequence[Job], n_jobs: int | None, backend: str, scheduler: str | None) -> Iterable[dict]:
    workers = n_jobs or default_workers()
    # Repetitions that can share a lockstep batch run as one task (the same numbers, fewer steps)
    sequential = backend == "sequential" or (backend == "loky" and workers == 1)
    groups = lockstep_groups(jobs, 1 if sequential else workers)
    if sequential or len(groups) <= 1 and backend != "dask":
        for group in groups:
            yield from execute_group(group)
        return
    from joblib import Parallel, delayed, parallel_config

    if backend == "loky":
        parallel = Parallel(n_jobs=workers, backend="loky", return_as="generator_unordered", batch_size=1)
        for results in parallel(delayed(execute_in_worker)(group) for group in groups):
            yield from results
        return
    with _dask_client(scheduler, workers) as client:
        with parallel_config(backend="dask", wait_for_workers_timeout=60):
            parallel = Parallel(n_jobs=-1, return_as="generator_unordered", batch_size=1)
            for results in parallel(delayed(execute_in_worker)(group) for group in groups):
                yield from results
        del client


@contextmanager
def _dask_client(scheduler: str | None, workers: int):
    """A client for the scheduler at ``scheduler``, or for a local cluster of ``workers`` processes."""
    require_dask()
    from dask.distributed import Client, LocalCluster

    if scheduler:
        client = Client(scheduler)
        try:
            yield client
        finally:
            client.close()
        return
    cluster = LocalCluster(n_workers=workers, threads_per_worker=1, dashboard_address=":0", processes=True)
    client = Client(cluster)
    try:
        yield client
    finally:
        client.close()
        cluster.close()
