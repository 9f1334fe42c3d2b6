"""``simulate(scenario) -> SimulationResult``: the engine's Python API."""

from __future__ import annotations

import math
import time as wallclock
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from app.engine.decimation import Decimator, DifferencedChannels, antialias_taps
from app.engine.differenced import (
    DIFFERENCE_ROWS, DIFFERENCED, ROUNDING, ROUNDING_FLOOR, differenced_coefficients,
)
from app.engine.equilibrium import rig_steady_state, static_equilibrium, steady_load
from app.engine.errors import SimulationCancelled, SimulationDiverged, UnsupportedScenario
from app.engine.exponential import integrate_chunk_exponential
from app.engine.kernel import (
    N_RECORD, N_RECORD_BENCH, N_STATE, N_STATE_BENCH, STATUS_NOT_FINITE, STATUS_OK, contact_forces, new_aux,
    profile_value, update_slip,
)
from app.engine.measurement import add_noise
from app.engine.model import (
    MAX_DISPLACEMENT, P_BENCH, P_CAGE_RATIO, BearingModel, build_model, defect_summary, lead_in_time, rig_rates,
)
from app.engine.rk4 import integrate_chunk
from app.engine.splitting import exponential_operators, linear_part
from app.engine.stepping import BearingModes, plan_steps, rk4_stable_step
from app.scenario.channels import BEARING_CHANNELS, BENCH_CHANNELS, describe_channel, per_ball_channel
from app.scenario.models import Scenario, load_scenario
from app.engine.version import ENGINE_VERSION  # bumped whenever a change alters simulated numbers
from app.signals import write_npz

CHUNK_STEPS = 16384

ProgressCallback = Callable[[float], bool | None]


@dataclass
class SimulationResult:
    """Signals and provenance of one simulation.

    Attributes
    ----------
    channels : name -> float64 array, ``time`` (s) first, every requested channel in SI units
    sample_rate : output rate, Hz
    engine_version : version of the engine that produced the numbers
    scenario_hash : SHA-256 of the canonical scenario JSON
    scenario : the validated scenario with every default filled in
    wall_time : wall-clock seconds spent in :func:`simulate`
    internal_steps : integrator steps taken
    internal_step : integrator step, s
    """

    channels: dict[str, np.ndarray]
    sample_rate: float
    engine_version: str
    scenario_hash: str
    scenario: dict
    wall_time: float
    internal_steps: int
    internal_step: float
    metadata: dict = field(default_factory=dict)

    def __getitem__(self, name: str) -> np.ndarray:
        return self.channels[name]

    def info(self) -> dict:
        """Provenance as a JSON-able dict (no signals)."""
        return {
            "engine_version": self.engine_version,
            "scenario_hash": self.scenario_hash,
            "sample_rate": self.sample_rate,
            "wall_time": self.wall_time,
            "internal_steps": self.internal_steps,
            "internal_step": self.internal_step,
            "units": {name: describe_channel(name).unit for name in self.channels},
            **self.metadata,
        }

    def save_npz(self, path: str | Path) -> None:
        """Write the signals file (:mod:`app.signals`): every channel in float64, the scenario and
        :meth:`info`."""
        write_npz(path, self.channels, self.scenario, self.info())


def _record_rows(outputs: list[str], n_balls: int, rig_rows: int) -> tuple[list[str], np.ndarray]:
    """Requested channel names (``time`` excluded) and their columns in the kernel's record."""
    base = {c.name: i for i, c in enumerate(BEARING_CHANNELS + BENCH_CHANNELS)}
    ball_row = N_RECORD + rig_rows
    names, rows = [], []
    for name in dict.fromkeys(outputs):
        if name == "time":
            continue
        split = per_ball_channel(name)
        if split is None:
            rows.append(base[name])
        else:
            prefix, ball = split
            rows.append(ball_row + (0 if prefix == "ball_release_" else n_balls) + ball - 1)
        names.append(name)
    return names, np.array(rows, dtype=np.int64)


def _slip_table(model: BearingModel, scenario: Scenario, total_time: float,
                rng: np.random.Generator) -> np.ndarray:
    """eps of every pass of every ball through the load zone, drawn up front from the seed."""
    if scenario.bearing.slip.mode != "random":
        return np.zeros((model.n_balls, 1))
    # A ball enters the zone once per cage turn; column 0 is never used (passes start at 1).  In
    # bench mode the speed may overshoot its command: room for 50 % more.
    margin = 1.5 if model.params[P_BENCH] else 1.0
    cage_turns = margin * model.params[P_CAGE_RATIO] * np.max(model.speed_v) * total_time / (2 * math.pi)
    return rng.uniform(0.0, 1.0, (model.n_balls, int(cage_turns) + 3))


def _rig_start(scenario: Scenario, model: BearingModel, y, omega0, load0, offsets, cos_off, sin_off):
    """Initial drive and loading states: at rest, or in the steady state of the commands."""
    if scenario.operation.start == "rest":
        return np.zeros(N_STATE_BENCH - N_STATE)
    if scenario.drive.control != "pid" or scenario.loading.control != "pid":
        raise UnsupportedScenario("operation.start 'steady' needs drive.control and loading.control 'pid'")
    if scenario.loading.load_spring_stiffness == 0:
        raise UnsupportedScenario("operation.start 'steady' needs loading.load_spring_stiffness > 0")
    n_b = model.n_balls
    fx, fy = contact_forces(y[0] - y[2], y[1] - y[3], y[10], model.params, model.race_defects,
                            model.ball_defects, offsets, cos_off, sin_off, np.empty(n_b), np.empty(n_b))
    try:
        return rig_steady_state(model, omega0, load0, math.hypot(fx, fy))
    except RuntimeError as exc:
        raise UnsupportedScenario(f"operation.start 'steady': {exc}") from None


def _linearisation_state(scenario: Scenario, model: BearingModel, omega0: float, load0: float,
                         bench: bool) -> np.ndarray:
    """Where L is taken: the bearing's static equilibrium under the largest load of the profile
    (the contact is stiffest there), the drive and loading in their initial state."""
    offsets = model.ball_base_angles
    cos_off, sin_off = np.cos(offsets), np.sin(offsets)
    start = static_equilibrium(model, load0, offsets, cos_off, sin_off)
    load = float(model.load_v[np.argmax(np.abs(model.load_v))])
    if bench:
        load = steady_load(model, load)
    state = start.copy()
    if abs(load) > abs(load0):
        state = static_equilibrium(model, load, offsets, cos_off, sin_off)
    if bench:
        state = np.concatenate([state, _rig_start(scenario, model, start, omega0, load0, offsets, cos_off, sin_off)])
    return state


def simulate(scenario: Scenario | dict | str, progress: ProgressCallback | None = None) -> SimulationResult:
    """Simulate one scenario of the test bearing.

    Parameters
    ----------
    scenario : a :class:`Scenario`, or a dict / JSON string / path validated into one
    progress : called after every chunk with the fraction done (0-1); returning ``False`` stops
        the simulation with :class:`SimulationCancelled`

    Returns
    -------
    SimulationResult

    Raises
    ------
    pydantic.ValidationError : the scenario is invalid (naming the field)
    UnsupportedScenario : valid, but not simulated by this engine version
    SimulationDiverged : the state became non-finite or ran away (message says when)
    SimulationCancelled : the progress callback returned ``False``
    """
    started = wallclock.perf_counter()
    if not isinstance(scenario, Scenario):
        scenario = load_scenario(scenario)
    model = build_model(scenario)
    bench = scenario.operation.mode == "bench"
    steady = not bench or scenario.operation.start == "steady"
    omega0 = profile_value(0.0, model.speed_t, model.speed_v) if steady else 0.0
    load0 = profile_value(0.0, model.load_t, model.load_v) if steady else 0.0
    if bench:
        load0 = steady_load(model, load0)
    exponential = scenario.simulation.integrator == "exponential"
    # The static state under the largest load: where L is taken, and the displacement scale of
    # the rounding below.  Its steady-start checks run for RK4 too, before any step.
    y_largest = _linearisation_state(scenario, model, omega0, load0, bench)
    L = modes = None
    if exponential:
        L = linear_part(model, y_largest)
        modes = BearingModes.of(L)
    plan = plan_steps(scenario, model, modes, rig_rates(model))
    bench_names = {c.name for c in BENCH_CHANNELS}
    rig_rows = N_RECORD_BENCH if any(name in bench_names for name in scenario.outputs) else 0
    names, rows = _record_rows(scenario.outputs, model.n_balls, rig_rows)
    taps = antialias_taps(plan.factor)
    filtered = np.array([describe_channel(n).anti_aliased for n in names], dtype=bool)
    # Above one step per sample the accelerations and contact forces come from second differences
    # of the displacements (DifferencedChannels): a point sample of an impact's acceleration
    # folds what lies above the internal Nyquist frequency into the band (docs/validation.md).
    # The differences see the state's rounding, eps |x| / h^2: a heavily loaded, soft support at a
    # sub-microsecond step would drown a quiet bearing in it; there aliasing is negligible anyway.
    rounding = ROUNDING * np.max(np.abs(y_largest[:5])) / plan.h**2
    differences = plan.factor > 1 and rounding < ROUNDING_FLOOR
    curved = [k for k, name in enumerate(names) if differences and name in DIFFERENCED]
    plain = [k for k in range(len(names)) if k not in curved]
    decimator = Decimator(taps, plan.factor, plan.first, plan.n_out, filtered[plain])
    last = decimator.last_needed_index
    if curved:
        differenced = DifferencedChannels(*differenced_coefficients([names[k] for k in curved], model),
                                          plan.h, plan.factor, plan.first, plan.n_out)
        last = max(last, differenced.last_needed_index)
    total_steps = last + 1
    # A rolling bearing started from the frozen static equilibrium rings for a few ms (the balls
    # start moving at full speed): when the record starts rolling, that happens before t = 0.
    first_step = -round(lead_in_time(model) / plan.h) if steady else 0

    seeds = np.random.SeedSequence(scenario.simulation.seed).spawn(2)
    slip_rng, noise_rng = (np.random.default_rng(s) for s in seeds)
    eps_table = _slip_table(model, scenario, (total_steps - first_step) * plan.h, slip_rng)

    n_b = model.n_balls
    offsets = model.ball_base_angles.copy()
    cos_off, sin_off = np.cos(offsets), np.sin(offsets)
    in_zone = np.zeros(n_b, dtype=np.int64)
    passes = np.zeros(n_b, dtype=np.int64)
    eps = np.zeros(n_b)
    p = model.params
    # The shaft angle at the start of the lead-in, so that it is 0 at t = 0.  Slip offsets first,
    # then the equilibrium they imply.
    theta0 = omega0 * first_step * plan.h
    update_slip(theta0, load0, p, model.ball_base_angles, eps_table,
                in_zone, passes, eps, offsets, cos_off, sin_off)
    y = static_equilibrium(model, load0, offsets, cos_off, sin_off, theta_s=theta0)
    if bench:
        y = np.concatenate([y, _rig_start(scenario, model, y, omega0, load0, offsets, cos_off, sin_off)])

    # The record holds what was asked for, a column per channel and a row per step (a step's
    # writes side by side): the sampled channels in the order of ``plain``, then the rows the
    # differenced channels are formed from.
    ball_row = N_RECORD + rig_rows
    wants_balls = rows.size > 0 and rows.max() >= ball_row
    sampled = [int(r) for r in rows[plain]]
    recorded = list(dict.fromkeys(sampled + ([int(r) for r in DIFFERENCE_ROWS] if curved else [])))
    columns = np.full(ball_row + (2 * n_b if wants_balls else 0), -1, dtype=np.int64)
    columns[recorded] = np.arange(len(recorded))
    record = np.empty((CHUNK_STEPS, len(recorded)))
    arguments = (p, model.rig, model.speed_t, model.speed_v, model.load_t, model.load_v,
                 model.race_defects, model.ball_defects, model.ball_base_angles, eps_table,
                 in_zone, passes, eps, offsets, cos_off, sin_off, record, columns, rig_rows)
    # Scratch arrays, owned here: the kernels allocate nothing (they run without reference counting).
    work, ball_work, aux = np.empty((10, y.size)), np.empty((2, n_b)), new_aux()
    averaged = np.zeros(len(recorded))  # columns whose jumps are averaged over the sample's cell
    averaged[columns[rows[plain][filtered[plain]]]] = 1.0
    edges = (rk4_stable_step(model), averaged, work, ball_work, np.zeros((3, record.shape[1])), aux)
    if exponential:
        ops = exponential_operators(L, plan.h, model)
        arguments += (ops.linear, ops.contact, ops.state, ops.forcing, *edges)
        kernel = integrate_chunk_exponential
    else:
        arguments += edges
        kernel = integrate_chunk
    step = first_step
    while step < total_steps:
        n = min(CHUNK_STEPS, total_steps - step)
        status, done = kernel(y, step, n, plan.h, *arguments)
        if status != STATUS_OK:
            t_fail = (step + done) * plan.h
            why = ("the state became NaN or infinite" if status == STATUS_NOT_FINITE else
                   f"a displacement exceeded {MAX_DISPLACEMENT * 1e3:g} mm (runaway)")
            raise SimulationDiverged(f"simulation diverged at t = {t_fail:.6f} s: {why}", t_fail)
        decimator.push(record[:n, :len(sampled)].T, step)
        if curved:
            differenced.push(record[:n, columns[DIFFERENCE_ROWS]].T, step)
        step += n
        if progress is not None and progress((step - first_step) / (total_steps - first_step)) is False:
            raise SimulationCancelled(f"cancelled at t = {step * plan.h:.6f} s")

    sample_rate = scenario.simulation.sample_rate
    channels = {"time": (plan.first + plan.factor * np.arange(plan.n_out)) * plan.h}
    noise = scenario.noise
    outputs = [None] * len(names)
    for i, k in enumerate(plain):
        outputs[k] = decimator.out[i]
    if curved:
        for k, signal in zip(curved, differenced.out):
            outputs[k] = signal
    for name, signal in zip(names, outputs):
        if noise.snr_db is not None and name in noise.channels:
            signal = add_noise(signal, noise.snr_db, noise_rng)
        channels[name] = signal
    return SimulationResult(
        channels=channels,
        sample_rate=sample_rate,
        engine_version=ENGINE_VERSION,
        scenario_hash=scenario.content_hash(),
        scenario=scenario.model_dump(mode="json"),
        wall_time=wallclock.perf_counter() - started,
        internal_steps=int(total_steps - first_step),
        internal_step=plan.h,
        metadata={"decimation_factor": plan.factor, "antialias_taps": int(taps.size), "step_limited_by": plan.reason,
                  "accelerations": "second differences of displacement" if curved else "samples",
                  "cage_angle_deg": math.degrees(float(model.ball_base_angles[0])),
                  "defects": defect_summary(scenario, model)},
    )
