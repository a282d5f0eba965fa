"""GCS step 3: the stability analysis at every instant of the schedule.

>>> from gcs_core import load_project, design
>>> from gcs_core.stability import analyze
>>> st = analyze(design(load_project("sample_projects/vls_pitch.json")))
>>> st.to_pandas().head(), st.passed, st.nichols().gain_db.shape

Definitions and the rules for infinite/NaN values are in ``docs/stability.md``.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from ..model import LoopModel, StackedSS, loop_model_from_design, open_loop_statespace
from ..model.loop import format_instants
from ..project import Requirements
from .. import threads
from .discrete import DiscreteStabilityResult, analyze_discrete, check_rate_against_crossover, discrete_columns
from .describing import LimitCycle, df_locus, nozzle_nonlinearities, predict_limit_cycles
from .fastloop import LoopEvaluator
from .grid import FrequencyGrid, adaptive_grid
from .margins import Crossings, grid_crossings, phase_margins, stability_interval
from .charpoly import closed_loop_poles_poly, closed_loop_polynomial, loop_zeros_poly
from .flex import FlexFigures, flex_classes, flex_figures, mode_poles
from .flex_dispersion import ModeWorstCase, mode_worst_case, worst_case_columns
from .nyquist import nyquist_unstable
from .poles import max_real_part
from .verdict import MAX_ORDER, cross_checked_poles, required_orders

__all__ = ["StabilityResult", "NicholsData", "analyze", "analyze_model", "with_mode_worst_case",
           "DEFAULT_FLEX_GAIN_DB", "DEFAULT_FLEX_PM_DEG"]

#: Flex-mode classification defaults when ``requirements`` does not give them.
DEFAULT_FLEX_GAIN_DB = -6.0
DEFAULT_FLEX_PM_DEG = 30.0


@dataclass(frozen=True)
class NicholsData:
    """Nichols-chart data.  ``omega`` [rad/s] (n, n_w) is one grid per instant (rows padded at
    the end by repeating their last frequency); ``gain_db`` and ``phase_deg`` (unwrapped along ω,
    starting in (−360°, 0.5°]) have the same shape.  ``loci`` maps each nozzle nonlinearity to
    the −1/N(A) locus: (A_deg, gain_db, phase_deg)."""

    t_s: np.ndarray
    omega: np.ndarray
    gain_db: np.ndarray
    phase_deg: np.ndarray
    loci: dict = field(default_factory=dict)

    def at(self, t_s: float):
        """(omega, gain_db, phase_deg) of the instant nearest ``t_s``, padding removed."""
        i = int(np.argmin(np.abs(self.t_s - t_s)))
        w = self.omega[i]
        keep = np.ones(w.size, bool)
        keep[1:] = w[1:] > w[:-1]
        return w[keep], self.gain_db[i, keep], self.phase_deg[i, keep]


@dataclass(frozen=True)
class StabilityResult:
    """Stability figures at each of n instants (arrays of shape (n,) unless said).

    stable : the verdict: max_real_pole [1/s] < 0 (closed-loop poles, Padé delay of order
        ``pade_order``) and no closed-loop pole in Re > 0 by the Nyquist count of the exact-delay
        L (``nyquist_unstable`` = 0); see ``verdict.py``.
    pade_order : (n,) int, the Padé order of each instant's poles (0 without a delay).
    nyquist_unstable : (n,) int, the closed-loop poles in Re > 0 by the Nyquist count.
    gm_low_db, gm_high_db : stability-interval margins [dB] (+inf when no crossing bounds the
        interval on that side); k_low, k_high the interval of the loop-gain multiplier;
        omega_gm_low, omega_gm_high [rad/s] of those crossings (NaN when there is none).
    pm_deg : the phase margin of smallest |PM| [deg] (+inf without 0 dB crossing), at omega_pm.
    delay_margin_s : extra delay the loop tolerates [s] (+inf without 0 dB crossing), at omega_dm.
    bend_peak_db, bend_peak_omega, bend_attenuated, bend_pm_deg, bend_class : (n, N) flex-mode
        figures (``flex.py``): |L| [dB] at the interior peak near ωᵢ, or at ωᵢ where the mode is
        attenuated (no interior maximum); bend_pm_deg the smallest distance of the phase from
        −180° + k·360° over the region where |L| > flex_gain_db (+inf without one); class
        "gain", "phase", "insufficient" or "unstable" (the mode's closed-loop pole in Re ≥ 0).
        ``flex`` holds the bands and regions as well.
    poles (n, nx) [rad/s] with poles_hidden (the integrator-off placeholder, and the padding of
        instants at a lower Padé order than the largest), zeros of L (n, nx + 1) with
        zeros_valid (NaN where invalid).
    crossings : every phase and gain crossing (CrossingTable each).
    mode_worst : the worst case of the flex figures over each mode's box of
        ``analysis.mode_dispersions`` (``flex_dispersion.py``), None without one.
    passes : requirement name → (n,) bool (``bendN_worst``: the worst case over mode N's box is
        gain- or phase-stabilised, where the project gives that box); ``passed`` is True when every instant passes all.
    At an unstable instant the margins are still the figures of the crossings (as MATLAB's
    allmargin reports them) but every requirement fails there.
    """

    t_s: np.ndarray
    stable: np.ndarray
    max_real_pole: np.ndarray
    gm_low_db: np.ndarray
    gm_high_db: np.ndarray
    k_low: np.ndarray
    k_high: np.ndarray
    omega_gm_low: np.ndarray
    omega_gm_high: np.ndarray
    pm_deg: np.ndarray
    omega_pm: np.ndarray
    delay_margin_s: np.ndarray
    omega_dm: np.ndarray
    bend_peak_db: np.ndarray
    bend_peak_omega: np.ndarray
    bend_pm_deg: np.ndarray
    bend_class: np.ndarray
    bend_attenuated: np.ndarray
    pade_order: np.ndarray
    nyquist_unstable: np.ndarray
    poles: np.ndarray
    poles_hidden: np.ndarray
    crossings: Crossings
    omega: np.ndarray
    passes: dict
    requirements: dict
    model: LoopModel
    warnings: tuple[str, ...] = ()
    #: the frequency grid (ω, L₀ = L·e^(jωτ), unwrapped phase, ln|L|)
    grid: FrequencyGrid | None = field(default=None, repr=False, compare=False)
    #: the flex-mode bands, peaks and regions
    flex: FlexFigures | None = field(default=None, repr=False, compare=False)
    #: whether ``zeros`` are available (computed on first access) or None
    with_zeros: bool = True
    #: instants of the limit-cycle prediction (None: all), computed on first access
    limit_cycle_instants: tuple | None = None
    #: the worst case over the mode dispersions (``analysis.mode_dispersions``), None without them
    mode_worst: ModeWorstCase | None = field(default=None, repr=False, compare=False)
    #: the sampled-data analysis (``discrete.py``) when the project has ``controller.sample_s``
    discrete: DiscreteStabilityResult | None = field(default=None, repr=False, compare=False)

    def _lazy(self, key, make):
        if key not in self.__dict__:
            object.__setattr__(self, key, make())
        return self.__dict__[key]

    @property
    def loop_pade_order(self) -> int:
        """The Padé order of ``loop`` and ``loops.npz``: the largest order of the verdict."""
        return int(max(self.model.pade_order, int(np.max(self.pade_order, initial=0))))

    @property
    def loop(self) -> StackedSS:
        """The stacked state-space open loop (Padé delay of order ``loop_pade_order``, one state
        order for the flight) of every instant, the model of ``loops.npz`` (built on first access)."""
        return self._lazy("_loop", lambda: open_loop_statespace(replace(self.model, pade_order=self.loop_pade_order)))

    @property
    def L(self) -> np.ndarray:
        """L(jω) on ``omega`` (n, n_w) complex, exact delay (computed on first access)."""
        return self.grid.L

    def _zeros(self):
        if not self.with_zeros:
            return None, None
        scale = np.max(np.where(self.poles_hidden, 0.0, np.abs(self.poles)), axis=1)
        return loop_zeros_poly(replace(self.model, pade_order=self.loop_pade_order), self.loop.A.shape[1], scale)

    @property
    def zeros(self) -> np.ndarray | None:
        """Zeros of L (n, nx + 1) [rad/s], NaN where invalid; None if not asked for.  Computed
        on first access (they are not needed by any margin or verdict)."""
        return self._lazy("_zeros_pair", self._zeros)[0]

    @property
    def zeros_valid(self) -> np.ndarray | None:
        return self._lazy("_zeros_pair", self._zeros)[1]

    @property
    def limit_cycles(self) -> tuple[LimitCycle, ...]:
        """Predicted limit cycles at ``limit_cycle_instants`` (computed on first access)."""
        return self._lazy("_limit_cycles", lambda: tuple(predict_limit_cycles(
            self.model, self.omega, self.L, self.crossings.phase, instants=self.limit_cycle_instants)))

    @property
    def n(self) -> int:
        return int(self.t_s.size)

    @property
    def n_modes(self) -> int:
        return int(self.bend_peak_db.shape[1])

    @property
    def passed(self) -> bool:
        """Every requirement met at every instant, by the continuous analysis and, for a sampled
        controller, by the sampled-data one (the loop the flight computer runs)."""
        return bool(np.all(self.passes["all"])) and (self.discrete is None or self.discrete.passed)

    def failures(self) -> dict:
        """Requirement name → times [s] where it fails (only the failing ones)."""
        return {k: self.t_s[~v] for k, v in self.passes.items() if k != "all" and not np.all(v)}

    def to_pandas(self):
        """``stability.csv``: one row per instant."""
        import pandas as pd

        cols = {
            "t_s": self.t_s, "stable": self.stable.astype(int), "max_real_pole": self.max_real_pole,
            "gm_low_db": self.gm_low_db, "gm_high_db": self.gm_high_db,
            "omega_gm_low_rad_s": self.omega_gm_low, "omega_gm_high_rad_s": self.omega_gm_high,
            "pm_deg": self.pm_deg, "omega_pm_rad_s": self.omega_pm,
            "delay_margin_s": self.delay_margin_s, "omega_dm_rad_s": self.omega_dm,
            "n_phase_crossings": np.bincount(self.crossings.phase.instant, minlength=self.n),
            "n_gain_crossings": np.bincount(self.crossings.gain.instant, minlength=self.n),
            "pade_order": self.pade_order, "nyquist_unstable": self.nyquist_unstable,
        }
        for j in range(self.n_modes):
            b = f"bend{j + 1}"
            cols[f"{b}_omega_rad_s"] = self.model.bend_omega[:, j]
            cols[f"{b}_peak_db"] = self.bend_peak_db[:, j]
            cols[f"{b}_peak_omega_rad_s"] = self.bend_peak_omega[:, j]
            cols[f"{b}_attenuated"] = self.bend_attenuated[:, j].astype(int)
            cols[f"{b}_pm_deg"] = self.bend_pm_deg[:, j]
            cols[f"{b}_class"] = self.bend_class[:, j]
        cols.update(worst_case_columns(self.mode_worst))
        for k, v in self.passes.items():
            cols[f"pass_{k}"] = v.astype(int)
        cols.update(discrete_columns(self))
        return pd.DataFrame(cols)

    def nichols(self) -> NicholsData:
        gain = self.grid.lnmag * (20.0 / np.log(10.0))
        loci = {}
        for nl in nozzle_nonlinearities(self.model):
            A, g, p = df_locus(nl)
            loci[nl.kind] = (np.rad2deg(A), g, p)
        return NicholsData(self.t_s, self.omega, gain, self.grid.phase_deg.copy(), loci)

    def minima(self) -> dict:
        """Name → (smallest value, time [s]) of gm_low_db, gm_high_db, pm_deg (|PM|) and delay_margin_s."""
        out = {}
        for name, v in (("gm_low_db", self.gm_low_db), ("gm_high_db", self.gm_high_db),
                        ("pm_deg", np.abs(self.pm_deg)), ("delay_margin_s", self.delay_margin_s)):
            i = int(np.argmin(v))
            out[name] = (float(v[i]), float(self.t_s[i]))
        return out

    def summary(self) -> str:
        """One line: verdict, the smallest margins and where, requirements."""
        n_unst = int(np.sum(~self.stable))
        head = (f"stable at all {self.n} instants" if n_unst == 0 else
                f"UNSTABLE at {n_unst}/{self.n} instants (first t = {self.t_s[~self.stable][0]:g} s)")
        mins = self.minima()
        parts = [f"gm_low {mins['gm_low_db'][0]:.2f} dB @ {mins['gm_low_db'][1]:g} s",
                 f"gm_high {mins['gm_high_db'][0]:.2f} dB @ {mins['gm_high_db'][1]:g} s",
                 f"|pm| {mins['pm_deg'][0]:.1f} deg @ {mins['pm_deg'][1]:g} s",
                 f"delay margin {1e3 * mins['delay_margin_s'][0]:.1f} ms @ {mins['delay_margin_s'][1]:g} s"]
        fails = self.failures()
        req = "requirements met" if not fails else "requirements FAILED: " + ", ".join(
            f"{k} ({v.size} instants)" for k, v in fails.items())
        raised = self.pade_order > self.model.pade_order
        pade = "" if not np.any(raised) else (f"; Padé order raised to {int(self.pade_order.max())} at "
                                             f"{int(raised.sum())} instants ({format_instants(self.t_s[raised])})")
        return f"{head}; min " + ", ".join(parts) + f"; {req}{pade}"

    def loops_arrays(self) -> dict:
        """The arrays of ``loops.npz``: the stacked Padé state-space open loop u → y, u = −y."""
        ol = self.loop
        return {"t_s": self.t_s, "A": ol.A, "B": ol.B, "C": ol.C, "D": ol.D,
                "states": np.array(ol.states), "pade_order": np.array(self.loop_pade_order),
                "delay_s": np.array(self.model.delay), "integrator_on": self.model.integrator_on,
                "feedback": np.array("u = -y"),
                **({} if self.discrete is None else self.discrete.loops_arrays())}


def _requirement_values(req: Requirements | None) -> dict:
    req = req or Requirements()
    vals = {k: getattr(req, k) for k in ("gm_low_db", "gm_high_db", "pm_deg", "delay_margin_s")
            if getattr(req, k) is not None}
    vals["flex_gain_db"] = DEFAULT_FLEX_GAIN_DB if req.flex_gain_db is None else req.flex_gain_db
    vals["flex_pm_deg"] = DEFAULT_FLEX_PM_DEG if req.flex_pm_deg is None else req.flex_pm_deg
    return vals


def requirement_passes(req: dict, stable, gm_low_db, gm_high_db, pm_deg, delay_margin_s, bend_class) -> dict:
    """Requirement name → (n,) bool: ``stable`` and each margin of ``req`` (the values of
    :func:`_requirement_values`) met at a stable instant, each mode's class ``gain`` or ``phase``
    (``bend_class`` (n, N)), and ``all``.  The continuous and the sampled-data analyses share it."""
    passes = {"stable": stable.copy()}
    if "gm_low_db" in req:
        passes["gm_low_db"] = stable & (gm_low_db >= req["gm_low_db"])
    if "gm_high_db" in req:
        passes["gm_high_db"] = stable & (gm_high_db >= req["gm_high_db"])
    if "pm_deg" in req:
        passes["pm_deg"] = stable & (np.abs(pm_deg) >= req["pm_deg"])
    if "delay_margin_s" in req:
        passes["delay_margin_s"] = stable & (delay_margin_s >= req["delay_margin_s"])
    for j in range(bend_class.shape[1]):
        passes[f"bend{j + 1}"] = stable & np.isin(bend_class[:, j], ("gain", "phase"))
    passes["all"] = np.logical_and.reduce(list(passes.values()))
    return passes


def analyze_model(model: LoopModel, requirements: Requirements | None = None, *, zeros: bool = True,
                  limit_cycle_instants=None, frequency_range=None, grid_options: dict | None = None,
                  warnings: tuple[str, ...] = ()) -> StabilityResult:
    """The full analysis of a :class:`LoopModel` (see :func:`analyze`)."""
    n = model.n
    # the closed-loop poles (roots of the characteristic polynomials, numba kernel, GIL
    # released) are found in a worker thread while this one builds the grid and the crossings
    # (numba kernels too, split over the other workers: threads.split); the polynomials (numpy)
    # are built here first, so the threads do not contend for the GIL
    poles_job = threads.pool().submit(closed_loop_poles_poly, model, 1.0, closed_loop_polynomial(model))
    ev = LoopEvaluator(model)
    grid = adaptive_grid(model, frequency_range=frequency_range, evaluator=ev, **(grid_options or {}))
    cr = grid_crossings(ev, grid.omega, grid.phase_deg, grid.arg_rational, grid.lnmag)
    k_low, k_high, w_low, w_high = stability_interval(cr.phase, n)
    with np.errstate(divide="ignore"):
        gm_low = -20.0 * np.log10(k_low)
        gm_high = 20.0 * np.log10(k_high)
    pm, w_pm, dm, w_dm = phase_margins(cr.gain, n)
    req = _requirement_values(requirements)
    fig = flex_figures(ev, grid, req["flex_gain_db"])
    nyq = nyquist_unstable(ev, grid, cr.phase)
    orders = required_orders(model, cr.gain.instant, cr.gain.omega)  # the Padé phase at the 0 dB crossings
    poles, hidden = poles_job.result()
    poles, hidden, orders, disagree = cross_checked_poles(model, orders, poles, hidden, nyq)
    mrp = max_real_part(poles, hidden)
    stable = (mrp < 0) & (nyq == 0)
    if np.any(disagree):
        warnings = tuple(warnings) + (
            f"the Padé poles (order up to {MAX_ORDER}) and the Nyquist count of the exact-delay loop disagree at "
            f"{format_instants(model.t_s[disagree])}: those instants are reported unstable unless both say stable",)
    cls = flex_classes(fig, mode_poles(model, poles, hidden), req["flex_gain_db"], req["flex_pm_deg"])
    passes = requirement_passes(req, stable, gm_low, gm_high, pm, dm, cls)
    lc_inst = None if limit_cycle_instants is None else tuple(np.atleast_1d(limit_cycle_instants).tolist())
    return StabilityResult(
        t_s=model.t_s, stable=stable, max_real_pole=mrp, gm_low_db=gm_low, gm_high_db=gm_high,
        k_low=k_low, k_high=k_high, omega_gm_low=w_low, omega_gm_high=w_high, pm_deg=pm, omega_pm=w_pm,
        delay_margin_s=dm, omega_dm=w_dm, bend_peak_db=fig.peak_db, bend_peak_omega=fig.peak_omega,
        bend_pm_deg=fig.phase_distance_deg, bend_class=cls, bend_attenuated=fig.attenuated, pade_order=orders,
        nyquist_unstable=nyq, poles=poles, poles_hidden=hidden, crossings=cr, omega=grid.omega,
        passes=passes, requirements=req, model=model,
        warnings=tuple(model.warnings) + tuple(warnings), grid=grid, flex=fig, with_zeros=bool(zeros),
        limit_cycle_instants=lc_inst,
    )


def with_mode_worst_case(result: StabilityResult, project, *, frequency_range=None,
                         grid_options: dict | None = None) -> StabilityResult:
    """``result`` with the worst case over the project's ``analysis.mode_dispersions`` (its
    ``mode_worst`` and the requirements ``bendN_worst``: stable and the worst class gain or phase);
    ``result`` itself when the project gives no non-empty box."""
    mw = mode_worst_case(result.model, project.analysis.mode_dispersions, project.requirements,
                         nominal_stable=result.stable, frequency_range=frequency_range,
                         grid_options=grid_options, source=project.source)
    if mw is None:
        return result
    passes = {k: v for k, v in result.passes.items() if k != "all"}
    for j in np.flatnonzero(mw.dispersed):
        passes[f"bend{j + 1}_worst"] = result.stable & np.isin(mw.cls[:, j], ("gain", "phase"))
    passes["all"] = np.logical_and.reduce(list(passes.values()))
    return replace(result, mode_worst=mw, passes=passes)


def analyze(design_result, *, time_shift_s: float = 0.0, scale: dict | None = None, zeros: bool = True,
            limit_cycle_instants=None, grid_options: dict | None = None,
            mode_dispersions: bool = True) -> StabilityResult:
    """GCS step 3 on a :class:`~gcs_core.pipeline.DesignResult`, at every schedule instant.

    ``time_shift_s`` [s] runs the vehicle Δt ahead of the flight software (gains, integrator
    windows, filter chain), ``scale`` multiplies vehicle columns (``{"M_alpha": 1.1, "M_beta": 0.9}``),
    see ``loop_model_from_design``.
    ``limit_cycle_instants``: indices of the instants where limit cycles are predicted
    (default: every instant).  The frequency range is ``analysis.frequency_range_rad_s`` when
    the project gives it, else automatic (``grid.feature_band``).
    ``mode_dispersions`` (default True) adds the worst case over ``analysis.mode_dispersions``
    (:func:`with_mode_worst_case`; about one nominal analysis per box sample and mode).  With
    ``controller.sample_s`` the sampled-data analysis runs too (``result.discrete``, the ``d_``
    columns), at the same time as the continuous one (``threads.concurrently``), which then also
    computes the loop zeros (``zeros=True``) instead of leaving them to their first access.
    """
    model = loop_model_from_design(design_result, time_shift_s=time_shift_s, scale=scale)
    project = design_result.project

    spec = project.digital_controller

    def continuous():
        result = analyze_model(model, project.requirements, zeros=zeros, limit_cycle_instants=limit_cycle_instants,
                               frequency_range=project.analysis.frequency_range, grid_options=grid_options)
        if mode_dispersions:
            result = with_mode_worst_case(result, project, frequency_range=project.analysis.frequency_range,
                                          grid_options=grid_options)
        if spec is not None and zeros:
            result.zeros  # noqa: B018 - computed here, while the longer sampled analysis runs
        return result

    if spec is None:
        return continuous()

    def sampled():  # its error, if any, is raised after the check of the rate against the crossover
        try:
            return analyze_discrete(model, spec, project.requirements)
        except Exception as exc:  # noqa: BLE001 - re-raised below
            return exc

    result, discrete = threads.concurrently([continuous, sampled])
    check_rate_against_crossover(spec, model, result)
    if isinstance(discrete, Exception):
        raise discrete
    out = replace(result, discrete=discrete)
    for key in ("_loop", "_zeros_pair"):  # what was computed on first access stays computed
        if key in result.__dict__:
            object.__setattr__(out, key, result.__dict__[key])
    return out
