"""One chunk of Monte Carlo runs: dispersed inputs → batched simulation → indexes and margins.

:func:`run_chunk` is the task a worker executes (in-process, a local process or a Dask worker).
It receives only plain data (:class:`ChunkTask`: the project JSON text, its base folder, the
``montecarlo`` dict and the run range), rebuilds the project and its design (cached per worker
process) and returns a dict of per-run columns (numpy arrays).

A chunk is the unit of the task and of the written files; its runs are simulated in batches of
at most :func:`batch_runs` runs (:func:`simulate_chunk`), so the per-run × per-step arrays of
one ``simulate_batch`` call (wind, sensor faults, recorded histories) never exceed the operator
limit ``max_montecarlo_batch_bytes`` whatever the chunk size.  Each run's arithmetic does not
depend on the other runs of its batch, so the columns are the same bit for bit whatever the
batch and chunk sizes.
"""

from __future__ import annotations

import hashlib
import re
from dataclasses import dataclass, replace

import numpy as np

from ..errors import InputError
from .spec import MonteCarloSpec, parse_spec, run_seeds, sample_runs

__all__ = ["ChunkTask", "run_chunk", "simulate_runs", "simulate_chunk", "select_scenario", "dispersed_margins",
           "runset_for", "data_inputs", "run_bytes", "batch_runs", "INDEX_COLUMNS", "MARGIN_COLUMNS"]

#: Per-run index columns (units in the names) taken from the simulation.
INDEX_COLUMNS = ("max_nozzle_deg", "max_nozzle_rate_deg_s", "time_saturated_s", "max_attitude_error_deg",
                 "max_q_alpha", "rise_time_s", "overshoot_pct", "settling_time_s", "diverged",
                 "diverged_at_s")
#: Minimum margins over the flight (schedule instants) of the dispersed loop.
MARGIN_COLUMNS = ("min_gm_low_db", "min_gm_high_db", "min_pm_deg", "min_delay_margin_s", "stable_all")


@dataclass(frozen=True)
class ChunkTask:
    """Plain data for one chunk: runs ``start`` … ``stop − 1`` (``chunk`` its number).
    ``inputs`` are the (role, name, SHA-256) of the data files the parent's design read: a
    worker that reads other bytes refuses to run (:func:`data_inputs`)."""

    project_text: str
    base_dir: str
    source: str
    spec: dict
    chunk: int
    start: int
    stop: int
    inputs: tuple = ()


def data_inputs(design_result) -> tuple:
    """(role, name, SHA-256) of the data files of a design (database, gain table): what the
    Monte Carlo fingerprint and the workers' check cover besides the project text."""
    return tuple(f.row() for f in design_result.input_files if not f.role.startswith("project"))


_CACHE: dict = {}


def _project_and_design(project_text: str, base_dir: str, source: str, inputs: tuple = ()):
    from ..pipeline import design
    from ..project import loads_project

    key = hashlib.sha256(f"{base_dir}\0{project_text}\0{inputs!r}".encode()).hexdigest()
    hit = _CACHE.get(key)
    if hit is None:
        project = loads_project(project_text, base_dir=base_dir, source=source)
        result = design(project)
        if inputs and data_inputs(result) != tuple(tuple(r) for r in inputs):
            got = dict(((r, n), h) for r, n, h in data_inputs(result))
            changed = [n for r, n, h in inputs if got.get((r, n)) != h] or ["the list of input files"]
            raise InputError("the input file changed while the Monte Carlo runs: this worker reads other "
                             "bytes than the run started with; rerun gcs montecarlo", source=changed[0])
        hit = (project, result)
        _CACHE.clear()  # one project at a time per worker process
        _CACHE[key] = hit
    return hit


def select_scenario(project, name: str | None):
    """The scenario called ``name``, or the first full-flight (not frozen-time) one, else the first."""
    from ..simulation import parse_scenarios

    scs = parse_scenarios(project)
    if not scs:
        raise InputError("the project has no scenarios to disperse", source=project.source, key="key 'scenarios'")
    if name is not None:
        for s in scs:
            if s.name == name:
                return s
        raise InputError(f"no scenario named '{name}' (have: {', '.join(s.name for s in scs)})",
                         source=project.source, key="key 'montecarlo.scenario'")
    return next((s for s in scs if not s.frozen), scs[0])


def time_shift_range(spec: MonteCarloSpec) -> tuple[float, float]:
    """(lowest, highest) time shift [s] any run of the spec can draw (the support of the
    ``time_shift_s`` dispersion, (0, 0) without it): the simulator cuts its segments for this
    range rather than for the runs of one batch, so a run's results never depend on its batch."""
    from .spec import DISPERSIONS

    for d in spec.dispersions:
        if DISPERSIONS[d.key][0] == "time_shift_s":
            lo, hi = d.dist.support()
            scale = DISPERSIONS[d.key][2]
            return lo * scale, hi * scale
    return 0.0, 0.0


def runset_for(spec: MonteCarloSpec, runs) -> tuple:
    """(RunSet, inputs) for run indices ``runs``: inputs maps CSV column → drawn values."""
    from ..simulation import RunSet
    from .spec import DISPERSIONS

    draws = sample_runs(spec, runs)
    seeds = run_seeds(spec.seed, runs)
    arrays = {"seed": seeds}
    inputs = {}
    for d in spec.dispersions:
        v = draws[d.key]
        inputs[d.column] = v
        arrays[d.field] = v * DISPERSIONS[d.key][2]
    if "gust_scale" in arrays or "wind_scale" in arrays:
        # RunSet.wind_scale multiplies every wind component, the gust included: divide it out so
        # that the gust factor is the gust's own (a zero profile factor also zeroes the gust).
        w = arrays.get("wind_scale", 1.0)
        g = arrays.get("gust_scale", 1.0)
        with np.errstate(divide="ignore", invalid="ignore"):
            arrays["gust_scale"] = np.where(np.asarray(w) > 0, g / np.asarray(w), 0.0) * np.ones(len(seeds))
    return RunSet.from_arrays(len(seeds), **arrays), inputs


def _freq_range(design_result):
    """One frequency range for every dispersed instant (so that the base grid, hence the
    margins of a run, never depend on the other runs of its batch)."""
    from ..model import loop_model_from_design
    from ..stability.grid import feature_band

    fr = design_result.project.analysis.frequency_range
    if fr is not None:
        return tuple(fr)
    lo, hi = feature_band(loop_model_from_design(design_result))
    return float(np.min(lo)) / 4.0, float(np.max(hi)) * 2.0


def dispersed_margins(design_result, runs, frequency_range=None, stack_runs: int = 1) -> dict:
    """Minimum stability margins over the schedule instants for each run of a RunSet.

    The loop of each run is the design's loop with its dispersed coefficients (Mα, Mβ, Mq, Zα,
    Zβ, bending ω and ζ factors), the plant at t + Δt (``time_shift_s``), the actuator bandwidth and
    delay factors; gains and the filter chain stay nominal.  Runs sharing the actuator are analysed in
    stacked calls of at most ``stack_runs`` runs (runs × instants); otherwise one call per
    distinct actuator.  One run per call by default: a stack of m runs holds m times the
    analysis arrays of the instants (6.4 MiB per run on the sample) for no gain in speed
    (0.049 s per run for 1 to 25 runs, docs/montecarlo.md "Memory"); each run's margins are the
    same bit for bit whatever the stack.  Returns columns (n_runs,): min_gm_low_db,
    min_gm_high_db, min_pm_deg (|PM|), min_delay_margin_s, stable_all, and ``passes``
    (requirement → (n_runs,) bool over every instant).
    """
    from ..model import build_loop_model, loop_model_from_design
    from ..stability import analyze_model

    project = design_result.project
    fr = frequency_range if frequency_range is not None else _freq_range(design_result)
    g = design_result.gains
    t = g.t_s
    n = t.size
    db = design_result.database
    nominal = loop_model_from_design(design_result)
    act = project.actuator
    n_runs = runs.n
    key = np.stack([runs.actuator_omega_scale, runs.actuator_delay_scale], axis=1) if act is not None \
        else np.ones((n_runs, 2))
    uniq, inv = np.unique(key, axis=0, return_inverse=True)
    inv = np.asarray(inv).reshape(-1)
    out = {c: np.zeros(n_runs) for c in MARGIN_COLUMNS}
    passes = {}
    step = max(1, int(stack_runs))
    stacks = []  # (actuator ω factor, delay factor, run indices) of each analyze_model call
    for gi, (om_s, dl_s) in enumerate(uniq):
        group = np.nonzero(inv == gi)[0]
        stacks.extend((om_s, dl_s, group[i:i + step]) for i in range(0, group.size, step))
    for om_s, dl_s, idx in stacks:
        sub = runs.select(idx)
        m = idx.size
        t_plant = np.clip(t[None, :] + sub.time_shift_s[:, None], db.t_s[0], db.t_s[-1]).ravel()
        c = db.at(t_plant)
        c = replace(c.with_columns(**sub.disperse(c, n)), t_s=np.tile(t, m))  # runs outer, instants inner
        tile = lambda a: None if a is None else np.tile(a, m)  # noqa: E731
        model = build_loop_model(project, c, tile(g.KP), tile(g.KI), tile(g.KD), tile(g.integrator_on))
        # the flight software's filter chain stays the nominal one (nominal times, nominal modes), tiled
        model = replace(model, filters=None if nominal.filters is None
                        else nominal.filters.select(np.tile(np.arange(n), m)))
        if act is not None:
            model = replace(model, actuator=replace(act, omega=act.omega * float(om_s), delay=act.delay * float(dl_s)))
        st = analyze_model(model, project.requirements, zeros=False, limit_cycle_instants=[], frequency_range=fr)
        shp = (m, n)
        out["min_gm_low_db"][idx] = np.min(st.gm_low_db.reshape(shp), axis=1)
        out["min_gm_high_db"][idx] = np.min(st.gm_high_db.reshape(shp), axis=1)
        out["min_pm_deg"][idx] = np.min(np.abs(st.pm_deg).reshape(shp), axis=1)
        out["min_delay_margin_s"][idx] = np.min(st.delay_margin_s.reshape(shp), axis=1)
        out["stable_all"][idx] = np.all(st.stable.reshape(shp), axis=1)
        for k, v in st.passes.items():
            passes.setdefault(k, np.zeros(n_runs, bool))[idx] = np.all(v.reshape(shp), axis=1)
    out["stable_all"] = out["stable_all"].astype(bool)
    out["passes"] = passes
    return out


def _nan(x):
    return np.nan if x is None else float(x)


def simulate_runs(design_result, spec: MonteCarloSpec, scenario, runs, *, frequency_range=None):
    """Simulate runs (indices) of the spec; returns (SimulationResult, columns dict)."""
    from ..simulation import performance, simulate_batch

    runs = np.atleast_1d(np.asarray(runs, dtype=np.int64))
    rs, inputs = runset_for(spec, runs)
    sim = simulate_batch(design_result, scenario, rs, record_step_s=spec.record_step_s,
                         time_shift_range=time_shift_range(spec))
    req = design_result.project.requirements
    cols = {"run": runs, "run_seed": rs.seed.copy()}
    cols.update(inputs)
    perf = [performance(sim, r, req) for r in range(rs.n)]
    for name in INDEX_COLUMNS:
        if name == "max_q_alpha":
            cols[name] = np.max(np.abs(sim.q_dyn[None, :] * sim["alpha_total"]), axis=1)
        elif name == "diverged":
            cols[name] = np.array([p["diverged"] for p in perf], dtype=bool)
        else:
            cols[name] = np.array([_nan(p.get(name)) for p in perf], dtype=float)
    verdict_names = list(perf[0]["verdict"]) if perf else []
    for v in verdict_names:
        cols[f"pass_{v}"] = np.array([p["verdict"][v]["pass"] for p in perf], dtype=bool)
    ok = np.array([p["pass"] for p in perf], dtype=bool)
    if spec.stability:
        mg = dispersed_margins(design_result, rs, frequency_range)
        for name in MARGIN_COLUMNS:
            cols[name] = mg[name]
        for k, v in mg["passes"].items():
            if k != "all":
                cols[f"pass_margin_{k}"] = v
        ok = ok & mg["passes"]["all"]
    cols["pass"] = ok
    return sim, cols


#: Per-run arrays per recorded sample besides the histories of ``SIGNALS``: the kernel's record
#: buffers (θ, α, θ_m, ω_m, u_c, β), q·α and |q·α| of the indexes, and one spare.
_PER_RECORD = 6 + 2 + 1
#: Per-run working arrays that do not scale with the steps [B]: the plant blocks of the segment
#: being integrated and their discretisation (a few (nx + 6)² matrices per run; 74 kB measured
#: on the 9-state test project), the kernel state, the run's RunSet entries.
_PER_RUN = 128 * 1024


def run_bytes(design_result, scenario, spec: MonteCarloSpec) -> int:
    """Bytes one run takes in a ``simulate_batch`` call of the Monte Carlo (an upper estimate):
    per recorded sample the histories and their buffers, per integration step the wind angle of
    attack and the additive sensor faults (bias, drift, noise), each twice (the array and the
    temporary that builds it), and the working arrays of :data:`_PER_RUN`."""
    from ..simulation.simulator import SIGNALS, _step_grid

    dt, n_steps = _step_grid(design_result.project, scenario)[:2]
    n_rec = n_steps // max(1, int(round(spec.record_step_s / dt))) + 1
    n_additive = sum(f.kind in ("bias", "drift", "noise") for f in scenario.faults)
    per_step = 2 * (int(scenario.wind.any) + n_additive)
    return 8 * ((len(SIGNALS) + _PER_RECORD) * n_rec + per_step * (n_steps + 1)) + _PER_RUN


def batch_runs(design_result, scenario, spec: MonteCarloSpec, limits=None) -> int:
    """Runs per ``simulate_batch`` call: as many as fit in ``max_montecarlo_batch_bytes``
    (:func:`run_bytes` each), at least one."""
    from ..limits import current_limits

    lim = limits or current_limits()
    return max(1, int(lim.max_montecarlo_batch_bytes // run_bytes(design_result, scenario, spec)))


_RUN_WARNING = re.compile(r"run (\d+): ")


def simulate_chunk(design_result, spec: MonteCarloSpec, scenario, runs, *, batch: int | None = None,
                   frequency_range=None) -> tuple[dict, list]:
    """(columns, warnings) of runs (indices), simulated in batches of ``batch`` runs (default
    :func:`batch_runs`): only one batch's signals and histories are alive at a time.  A warning
    about a run of a batch names its run number."""
    runs = np.atleast_1d(np.asarray(runs, dtype=np.int64))
    batch = max(1, int(batch or batch_runs(design_result, scenario, spec)))
    fr = frequency_range
    if fr is None and spec.stability:
        fr = _freq_range(design_result)
    parts, warnings = [], []
    for i in range(0, runs.size, batch):
        sub = runs[i:i + batch]
        sim, cols = simulate_runs(design_result, spec, scenario, sub, frequency_range=fr)
        for w in sim.warnings:
            m = _RUN_WARNING.match(w)  # "run K: …", K the place in the batch
            if m:
                w = f"run {sub[int(m.group(1))]}: {w[m.end():]}"
            if w not in warnings:
                warnings.append(w)
        parts.append(cols)
        del sim  # before the next batch is simulated
    return {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}, warnings


def _design_of_inputs(inputs: dict):
    """(project, design) rebuilt and validated from a session's plain design inputs
    (``gcs_core.transport``), cached per worker process, one design at a time."""
    from ..transport import design_from_inputs

    h = hashlib.sha256(inputs["project"]["text"].encode())
    h.update(repr(inputs.get("gain_edits", ())).encode())
    db = inputs["database"]
    for name in sorted(db["columns"]):
        h.update(name.encode())
        h.update(np.ascontiguousarray(db["columns"][name], float).tobytes())
    h.update(np.ascontiguousarray(db["t_s"], float).tobytes())
    key = ("inputs", h.hexdigest())
    hit = _CACHE.get(key)
    if hit is None:
        project, _, result = design_from_inputs(inputs)
        hit = (project, result)
        _CACHE.clear()
        _CACHE[key] = hit
    return hit


def run_chunk(task: ChunkTask, design_result=None) -> dict:
    """Execute one chunk (the worker entry point): ``{"chunk", "columns", "warnings"}``.

    ``design_result`` is the caller's design (in-process execution), or a session's design
    inputs in their plain form (a dict of ``gcs_core.transport.design_inputs``: a Dask worker
    rebuilds and re-validates the project, its database and its gain edits, once per process);
    without either a worker process rebuilds the design from the project text (cached per
    process, one project at a time).
    """
    if isinstance(design_result, dict):
        project, design_result = _design_of_inputs(design_result)
    elif design_result is not None:
        project = design_result.project
    else:
        project, design_result = _project_and_design(task.project_text, task.base_dir, task.source, task.inputs)
    spec = parse_spec(project, **task.spec)
    scenario = select_scenario(project, spec.scenario)
    cols, warnings = simulate_chunk(design_result, spec, scenario, np.arange(task.start, task.stop))
    return {"chunk": task.chunk, "columns": cols, "warnings": warnings}
