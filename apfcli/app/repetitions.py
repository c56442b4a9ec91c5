"""Repetitions with controlled noise: the same scenario and planner run N times, each repetition with its
own random generator from ``numpy.random.SeedSequence(seed).spawn(N)``, so that the same seed gives the
same bytes and repetition i can be rerun alone (``SeedSequence(seed).spawn(N)[i]``).

What is perturbed (:class:`Noise`, every standard deviation 0 by default, i.e. today's deterministic run):
the start position (Gaussian, per axis) and heading; each moving disc's phase (a time offset of its whole
motion) and speed (a factor ~ N(1, sigma)); the planner's range sensors (apfcli.sensors); and the actuation (a Gaussian error on each command before the
simulator's limits, so the limits still hold). Each repetition draws, in this order: the start (2), the
heading (1), the discs' phases (M) and speed factors (M), then step by step the sonar errors and the
actuation errors.

Repetitions whose discs are not perturbed run together in the lockstep engine; perturbed discs make each
repetition its own scene, run one after another.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from apfcli.scenario import Noise, PlannerSpec, Scenario


@dataclass
class Repetitions:
    """N repetitions of one scenario x planner: per-repetition arrays and the seed that makes them."""

    scenario: Scenario
    planner: str
    seed: int
    starts: np.ndarray  # (N, 2) the perturbed starts
    headings: np.ndarray  # (N,) rad
    status: np.ndarray  # (N,) str
    time: np.ndarray
    targets_reached: np.ndarray
    path_length: np.ndarray
    min_clearance: np.ndarray
    escapes: np.ndarray

    def __len__(self) -> int:
        return len(self.status)

    def to_dataframe(self, shortest_path_length: float | None = None):
        """:meth:`rows` as a pandas DataFrame (pandas is needed for this only)."""
        from apfcli.frames import dataframe

        return dataframe(self.rows(shortest_path_length))

    def rows(self, shortest_path_length: float | None = None) -> list[dict]:
        """One row per repetition (scenario, planner, repetition, seed, outcome, ratio when reached)."""
        out = []
        for i in range(len(self)):
            reached = self.status[i] == "reached"
            ratio = (
                float(self.path_length[i] / shortest_path_length)
                if reached and shortest_path_length
                else None
            )
            out.append(
                {
                    "scenario": self.scenario.name,
                    "planner": self.planner,
                    "repetition": i,
                    "seed": self.seed,
                    "status": str(self.status[i]),
                    "time": float(self.time[i]),
                    "targets_reached": int(self.targets_reached[i]),
                    "path_length": float(self.path_length[i]),
                    "path_length_ratio": ratio,
                    "min_clearance": float(self.min_clearance[i]),
                    "escapes": int(self.escapes[i]),
                    "start_x": float(self.starts[i, 0]),
                    "start_y": float(self.starts[i, 1]),
                }
            )
        return out


def generators(seed: int, count: int) -> list[np.random.Generator]:
    """One independent generator per repetition (SeedSequence(seed).spawn(count))."""
    return [np.random.default_rng(child) for child in np.random.SeedSequence(seed).spawn(count)]


def generator(seed: int, repetition: int) -> np.random.Generator:
    """Repetition ``repetition``'s generator alone: ``SeedSequence(seed).spawn(N)[repetition]`` is
    ``SeedSequence(seed, spawn_key=(repetition,))`` whatever N is."""
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(repetition,)))


def draw(
    scenario: Scenario, rng: np.random.Generator, noise: Noise, base_heading: float
) -> tuple[np.ndarray, float, Scenario]:
    """One repetition's draws before it runs, in the documented order: its start (2 numbers), its heading
    (1), the moving discs' phases (M) and speed factors (M); a field that is 0 draws nothing. Returns the
    start (not yet checked for clearance), the heading (rad) and the scene (discs perturbed)."""
    start = np.asarray(scenario.robot.start, dtype=float)
    n_discs = len(scenario.moving_discs())
    if noise.start > 0:
        start = start + rng.normal(0.0, noise.start, 2)
    heading = base_heading + (math.radians(rng.normal(0.0, noise.heading)) if noise.heading > 0 else 0.0)
    phases = rng.normal(0.0, noise.disc_phase, n_discs) if noise.disc_phase > 0 else np.zeros(n_discs)
    factors = rng.normal(1.0, noise.disc_speed, n_discs) if noise.disc_speed > 0 else np.ones(n_discs)
    scene = perturbed_discs(scenario, phases, factors) if noise.moves_discs else scenario
    return start, float(heading), scene


def perturbed_discs(scenario: Scenario, phases: np.ndarray, factors: np.ndarray) -> Scenario:
    """The scenario with moving disc j's motion shifted by ``phases[j]`` seconds and its speed multiplied by
    ``factors[j]``: a constant-velocity disc starts where it would be at that time (bounces included), a
    waypoint disc has its waypoint times scaled by 1/factor and shifted by the phase."""
    from apfcli.engine.world import MovingDiscs

    discs = scenario.moving_discs()
    if not discs:
        return scenario
    obstacles = list(scenario.obstacles)
    bounds = np.array(scenario.workspace.bounds, dtype=float)
    for j, (index, disc) in enumerate(discs):
        factor = max(float(factors[j]), 0.0)
        phase = float(phases[j])
        if disc.waypoints is None:
            velocity = [v * factor for v in disc.velocity]
            moved = disc.model_copy(update={"velocity": velocity})
            # where the sped-up disc is at time `phase`, and how it moves there (the bounce's triangle wave
            # extends to negative times, so a negative phase is the motion run back)
            position, now = MovingDiscs([(index, moved)], bounds).state(phase)
            update = {
                "start": [float(position[0, 0]), float(position[0, 1])],
                "velocity": [float(v) for v in now[0]],
            }
            obstacles[index] = disc.model_copy(update=update)
        else:
            scale = 1.0 / factor if factor > 0 else math.inf
            waypoints = [[t * scale - phase, x, y] for t, x, y in disc.waypoints]
            obstacles[index] = disc.model_copy(update={"waypoints": waypoints})
    return scenario.model_copy(update={"obstacles": obstacles})


def repeat(
    scenario: Scenario,
    planner: PlannerSpec | str | None,
    count: int,
    seed: int = 0,
    noise: Noise | None = None,
) -> Repetitions:
    """Run ``count`` repetitions (module docstring)."""
    from apfcli.engine.simulator import default_headings, simulate_many
    from apfcli.engine.world import World

    if count < 1:
        raise ValueError(f"repetitions: at least 1, not {count}")
    noise = noise or Noise()
    spec = (
        planner
        if isinstance(planner, PlannerSpec)
        else (scenario.planner_spec_for(planner) if isinstance(planner, str) else scenario.planner_spec)
    )
    rngs = generators(seed, count)
    start = np.asarray(scenario.robot.start, dtype=float)
    base_heading = default_headings(scenario, start[None])[0]
    starts = np.empty((count, 2))
    headings = np.empty(count)
    scenes: list[Scenario] = []
    for i, rng in enumerate(rngs):
        starts[i], headings[i], scene = draw(scenario, rng, noise, base_heading)
        scenes.append(scene)
    # a jittered start inside an obstacle (or outside the box) is moved back to the nominal start: a
    # repetition must start where the robot can be
    clear = World(scenario).clearance(starts, 0.0) > 0
    starts[~clear] = start
    fields = ("status", "time", "targets_reached", "path_length", "min_clearance", "escapes")
    results: dict[str, list] = {name: [] for name in fields}
    groups = (
        [(list(range(count)), scenario)]
        if not noise.moves_discs
        else [([i], s) for i, s in enumerate(scenes)]
    )
    for members, scene in groups:
        outcomes = simulate_many(
            scene,
            starts[members],
            spec,
            headings=headings[members],
            actuation_noise=noise.actuation,
            generators=[rngs[i] for i in members] if noise.draws_during_run else None,
            sensor_sigma=noise.sensor_sigma,
            sensor_dropout=noise.sensor_dropout,
        )
        for name in fields:
            results[name].extend(getattr(outcomes, name))
    return Repetitions(
        scenario=scenario,
        planner=spec.display_name,
        seed=seed,
        starts=starts,
        headings=headings,
        **{name: np.array(values) for name, values in results.items()},
    )


@dataclass(frozen=True)
class Repetition:
    """One repetition ready to run: its start, heading, scene and generator (after its set-up draws)."""

    seed: int
    index: int
    start: np.ndarray  # (2,) the start it drew, moved back to the nominal start if not clear
    heading: float  # rad
    scene: Scenario  # the scenario with its discs perturbed (the robot as in the file)
    generator: np.random.Generator  # positioned after the set-up draws: the run's own draws follow

    @property
    def robot_scene(self) -> Scenario:
        """The scene with the robot at its drawn start and heading (for metrics and figures)."""
        from apfcli.planners.base import robot_scenario

        return robot_scenario(self.scene, self.start, self.heading)


def prepare(scenario: Scenario, seed: int, repetition: int) -> Repetition:
    """Repetition ``repetition`` of ``seed`` under the scenario's own `noise`, exactly as :func:`repeat`
    draws it (the same generator, the same order, the same fall-back to the nominal start)."""
    from apfcli.engine.simulator import default_headings
    from apfcli.engine.world import World

    noise = scenario.noise_model
    rng = generator(seed, repetition)
    nominal = np.asarray(scenario.robot.start, dtype=float)
    base_heading = default_headings(scenario, nominal[None])[0]
    start, heading, scene = draw(scenario, rng, noise, base_heading)
    if not World(scenario).clearance(start[None], 0.0)[0] > 0:
        start = nominal
    return Repetition(seed, repetition, start, heading, scene, rng)


def simulate_repetitions(
    scenario: Scenario, spec: PlannerSpec, repetitions: list[Repetition], progress=None
) -> list:
    """Full runs (apfcli.sim.Run) of ``repetitions`` of ``scenario``, in lockstep: every repetition must
    share its scene (no disc perturbed, or a single repetition). Each run's scenario is its robot scene.
    Robot i of the batch gives what it gives alone (docs/engine.md), so grouping changes no number."""
    import dataclasses

    from apfcli.engine.simulator import simulate_many

    scene = repetitions[0].scene
    if len(repetitions) > 1 and scenario.noise_model.moves_discs:
        raise ValueError("repetitions with perturbed discs each run in their own scene")
    noise = scenario.noise_model
    runs = simulate_many(
        scene,
        np.array([r.start for r in repetitions]),
        spec,
        headings=np.array([r.heading for r in repetitions]),
        record="full",
        progress=progress,
        actuation_noise=noise.actuation,
        generators=[r.generator for r in repetitions] if noise.draws_during_run else None,
        sensor_sigma=noise.sensor_sigma,
        sensor_dropout=noise.sensor_dropout,
    )
    return [
        dataclasses.replace(run, scenario=r.robot_scene) for run, r in zip(runs, repetitions, strict=True)
    ]
