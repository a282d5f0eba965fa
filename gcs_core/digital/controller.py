"""The discrete flight controller: PI + rate law, then the discrete sections (the filter chain).

One object, :class:`DigitalController`, holds the coefficients at n rows.  The rows are the
sample instants of a simulation (gains from :func:`gains_at_samples`, interpolated per sample)
or the analysis instants (fixed gains at each).  Its difference equations are written once,
in :meth:`DigitalController.step`; :meth:`DigitalController.statespace` is the same system as
matrices (checked equal in ``tests/core/test_digital_controller.py``).

Law at sample k (T the period, e_k = θref_k − θ_m,k, on_k the integrator flag)::

    ξ_k      = s_k + c·T·on_k·e_k                         integral of on·e, c = 0 | 1 | ½
    s_{k+1}  = s_k + T·on_k·e_k                           (held where the integrator is off)
    v_k      = KP_k·e_k + KI_k·ξ_k − KD_k·ω_m,k            β_c before the sections
    β_c,k    = sections(v)_k                              Direct Form II transposed

c = 0 forward Euler (ξ_k = T·Σ_{j<k} on_j·e_j, I(z) = T/(z − 1)), c = 1 backward Euler
(I(z) = Tz/(z − 1)), c = ½ Tustin (trapezoids, I(z) = (T/2)(z + 1)/(z − 1)).  β_c is the nozzle
command of ``docs/conventions.md`` (positive sign); the loop form y = −β_c is
:meth:`DigitalController.loop_statespace`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..design.gains import integrator_mask
from ..model.loop import INTEGRATOR_OFF_POLE
from .sections import ContinuousSection, DiscreteSection, notch_section
from .spec import DigitalControllerSpec, section_block, section_key
from .statespace import DiscreteStackedSS, dseries

__all__ = ["DigitalController", "SampledGains", "gains_at_samples", "build_digital_controller", "chain_arguments",
           "INTEGRATOR_FEEDTHROUGH", "CONTROLLER_INPUTS"]

#: c of ξ_k = s_k + c·T·on_k·e_k for each integrator form.
INTEGRATOR_FEEDTHROUGH = {"forward_euler": 0.0, "backward_euler": 1.0, "tustin": 0.5}
#: Inputs of :meth:`DigitalController.step` and :meth:`DigitalController.statespace`.
CONTROLLER_INPUTS = ("theta_ref", "theta_meas", "rate_meas")


@dataclass(frozen=True)
class SampledGains:
    """Gains at sample times ``t_s`` (n,): KP [rad/rad], KI [1/s], KD [s], ``integrator_on``."""

    t_s: np.ndarray
    KP: np.ndarray
    KI: np.ndarray
    KD: np.ndarray
    integrator_on: np.ndarray


def gains_at_samples(t_table, KP, KI, KD, integrator_on, t_samples, off_windows=None) -> SampledGains:
    """The gains flight software uses at each sample time ``t_samples`` [s] (flight time).

    * KP, KD: linear interpolation between the gain-table rows ``t_table`` [s] (``np.interp``;
      the end rows are held outside the table).
    * ``integrator_on``: the flag of the table row at or before the sample (the first row before
      the table).  With ``off_windows`` (absolute closed intervals [t0, t1], the design rule of
      ``docs/conventions.md``, e.g. :func:`gcs_core.design.gains.integrator_windows`) the windows
      give the exact edges: the flag is off inside a window, and elsewhere it is the row rule
      with the rows inside a window counted as on, so a table's own off rows outside every
      window (a heritage table) still switch the integrator off.
    * KI: 0 where the integrator is off; elsewhere interpolated between the nearest table rows
      on either side where the integrator is on (across a window if one lies between them), so
      the KI = 0 of the off rows is never blended in: KI does not ramp down next to a window.
      Between two on rows this is the plain interpolation of the table.

    The gains are taken at the sampling instant and held for that sample's computation: they
    never change inside a sample.
    """
    tt = np.asarray(t_table, float)
    t = np.atleast_1d(np.asarray(t_samples, float))
    on_rows = np.asarray(integrator_on, bool)
    KP_s = np.interp(t, tt, np.asarray(KP, float))
    KD_s = np.interp(t, tt, np.asarray(KD, float))
    flags = on_rows if off_windows is None else on_rows | ~integrator_mask(tt, off_windows)
    on = flags[np.clip(np.searchsorted(tt, t, side="right") - 1, 0, tt.size - 1)]
    if off_windows is not None:
        on = on & integrator_mask(t, off_windows)
    if np.any(on_rows):
        KI_s = np.where(on, np.interp(t, tt[on_rows], np.asarray(KI, float)[on_rows]), 0.0)
    else:
        KI_s = np.zeros_like(t)
    return SampledGains(t, KP_s, KI_s, KD_s, on)


@dataclass(frozen=True)
class DigitalController:
    """PI + rate law followed by discrete ``sections``, coefficients at n rows.

    ``KP``, ``KI``, ``KD``, ``integrator_on`` (n,) (KI = 0 where the integrator is off);
    ``sections`` each with n rows; ``sample_s`` T [s]; ``integrator`` the form
    ("forward_euler", "backward_euler", "tustin"); ``compute_delay_s`` the time from sampling to
    the command output (not part of these equations: it belongs to the plant side, see
    ``docs/digital-controller.md``); ``t_s`` the time of each row (informative).

    State vector (``states``): [ξ-accumulator s, section states in chain order]; inputs
    :data:`CONTROLLER_INPUTS` = (θref, θ_m, ω_m) [rad, rad, rad/s]; output β_c [rad].  A
    controller with one row applies it at every sample.
    """

    sample_s: float
    integrator: str
    KP: np.ndarray
    KI: np.ndarray
    KD: np.ndarray
    integrator_on: np.ndarray
    sections: tuple[DiscreteSection, ...] = ()
    compute_delay_s: float = 0.0
    t_s: np.ndarray | None = None

    @property
    def n(self) -> int:
        return self.KP.size

    @property
    def nx(self) -> int:
        return 1 + sum(s.order for s in self.sections)

    @property
    def states(self) -> tuple[str, ...]:
        return ("xi",) + tuple(x for s in self.sections for x in s.states)

    @property
    def feedthrough(self) -> float:
        """c of the integrator form."""
        return INTEGRATOR_FEEDTHROUGH[self.integrator]

    # ---- the difference equations ---------------------------------------------------------
    def initial_state(self, batch_shape=()) -> np.ndarray:
        """Zero state, shape batch_shape + (nx,)."""
        shape = (batch_shape,) if isinstance(batch_shape, (int, np.integer)) else tuple(batch_shape)
        return np.zeros(shape + (self.nx,))

    def step(self, state, u, k: int = 0):
        """One sample: (state_{k+1}, β_c,k) from state_k (…, nx) and u_k (…, 3) = (θref, θ_m, ω_m),
        with the coefficients of row k (row 0 for a one-row controller).  Pure numpy, batched
        over the leading axes (runs)."""
        r = k if self.n > 1 else 0
        T = self.sample_s
        state = np.asarray(state, float)
        u = np.asarray(u, float)
        e = u[..., 0] - u[..., 1]
        ei = e * float(self.integrator_on[r])
        s = state[..., 0]
        v = self.KP[r] * e + self.KI[r] * (s + self.feedthrough * T * ei) - self.KD[r] * u[..., 2]
        new = np.empty(np.broadcast_shapes(state.shape, e.shape + (self.nx,)))
        new[..., 0] = s + T * ei
        j = 1
        for sec in self.sections:
            b0, b1, b2 = sec.beta[r]
            a1, a2 = sec.alpha[r]
            y = b0 * v + state[..., j]
            if sec.order == 2:
                new[..., j] = b1 * v - a1 * y + state[..., j + 1]
                new[..., j + 1] = b2 * v - a2 * y
            else:
                new[..., j] = b1 * v - a1 * y
            j += sec.order
            v = y
        return new, v

    def run(self, u, state=None):
        """β_c for a sequence u (n_samples, …, 3); sample k uses row k.  Returns (β_c (n_samples,
        …), final state)."""
        u = np.asarray(u, float)
        x = self.initial_state(u.shape[1:-1]) if state is None else np.asarray(state, float)
        out = np.empty(u.shape[:-1])
        for k in range(u.shape[0]):
            x, out[k] = self.step(x, u[k], k)
        return out, x

    # ---- the same system as matrices -------------------------------------------------------
    def _pi_block(self, loop: bool) -> DiscreteStackedSS:
        n, T, c = self.n, self.sample_s, self.feedthrough
        on = np.asarray(self.integrator_on, bool)
        onf = on.astype(float)
        g = self.KP + c * T * onf * self.KI
        if loop:  # inputs (θ_m, ω_m), θref = 0, output y = −v; placeholder where off
            A = np.where(on, 1.0, np.exp(-INTEGRATOR_OFF_POLE * T)).reshape(n, 1, 1)
            B = np.stack([-T * onf, np.zeros(n)], axis=1)[:, None, :]
            C = (-self.KI).reshape(n, 1, 1)
            D = np.stack([g, self.KD], axis=1)[:, None, :]
            inputs, outputs = CONTROLLER_INPUTS[1:], ("y",)
        else:
            A = np.ones((n, 1, 1))
            B = (T * onf[:, None] * np.array([1.0, -1.0, 0.0])).reshape(n, 1, 3)
            C = self.KI.reshape(n, 1, 1).astype(float)
            D = np.stack([g, -g, -self.KD], axis=1)[:, None, :]
            inputs, outputs = CONTROLLER_INPUTS, ("beta_c",)
        return DiscreteStackedSS(A, B, C, D, T, ("xi",), inputs, outputs)

    def _chain(self, loop: bool) -> DiscreteStackedSS:
        sys = self._pi_block(loop)
        for sec in self.sections:
            A, B, C, D = sec.statespace()
            sys = dseries(sys, DiscreteStackedSS(A, B, C, D, self.sample_s, sec.states, sys.outputs, sys.outputs))
        return sys

    def statespace(self) -> DiscreteStackedSS:
        """x_{k+1} = A_k x_k + B_k u_k, β_c,k = C_k x_k + D_k u_k, u = (θref, θ_m, ω_m): the
        equations of :meth:`step` as stacked (n, …) matrices (ξ held where the integrator is off:
        A = 1, B = 0 on that state)."""
        return self._chain(loop=False)

    def loop_statespace(self) -> DiscreteStackedSS:
        """The controller as the analysis sees it: inputs (θ_m, ω_m) samples, output
        y = −β_c (θref = 0), closed loop u = −y: the discrete counterpart of
        :func:`gcs_core.model.statespace.controller_statespace` followed by the notch.

        y/θ_m = (KP + KI·I(z))·N(z), y/ω_m = KD·N(z), I(z) the integrator form.  Where the
        integrator is off, ξ is a decoupled placeholder at z = e^{−T·INTEGRATOR_OFF_POLE} (the
        image of the continuous placeholder pole s = −1 rad/s), so the order is the same over the
        flight; it is to be hidden from verdicts as in the continuous analysis.
        """
        return self._chain(loop=True)

    def coefficients(self) -> dict[str, np.ndarray]:
        """Every coefficient per row, for exports: KP, KI, KD, integrator_on, and
        ``{section}_b0, _b1, _b2, _a1, _a2`` of each section (z⁻¹ convention, a0 = 1)."""
        out = {"KP": self.KP, "KI": self.KI, "KD": self.KD, "integrator_on": self.integrator_on}
        if self.t_s is not None:
            out = {"t_s": self.t_s, **out}
        for sec in self.sections:
            for i in range(3):
                out[f"{sec.name}_b{i}"] = sec.beta[:, i]
            for i in range(2):
                out[f"{sec.name}_a{i + 1}"] = sec.alpha[:, i]
        return out


def _rows(x, n):
    a = np.atleast_1d(np.asarray(x))
    if a.size == 1 and n > 1:
        return np.full(n, a.item(), dtype=a.dtype)
    if a.size != n:
        raise ValueError(f"expected {n} rows, got {a.size}")
    return a


def build_digital_controller(spec: DigitalControllerSpec, KP, KI, KD, integrator_on, notch=None, filters=(),
                             t_s=None, notch_key: str = "key 'notch.omega_rad_s'",
                             filter_keys=None, filter_blocks=None) -> DigitalController:
    """The discrete controller of ``spec`` at n rows.

    ``KP``, ``KI``, ``KD``, ``integrator_on``: (n,) or scalars (e.g. a :class:`SampledGains`'
    arrays); KI is forced to 0 where the integrator is off.  ``notch``: None, a
    :class:`ContinuousSection` or (ω [rad/s], ζ_zero, ζ_pole), scalars or (n,), discretised
    with ``spec``'s "notch" method and prewarp; ``filters``: continuous sections after the notch
    (the "filters" block, or ``filter_blocks[i]``: "notch" for a notch section of the project's
    chain).  A centre frequency at or above Nyquist raises an InputError naming ``notch_key``
    (or ``filter_keys[i]``) and the first offending time of ``t_s``.
    """
    sizes = [np.size(x) for x in (KP, KI, KD, integrator_on)]
    if isinstance(notch, ContinuousSection):
        sizes.append(notch.n)
    elif notch is not None:
        sizes.append(np.size(notch[0]))
    sizes += [f.n for f in filters]
    n = max(sizes)
    on = _rows(integrator_on, n).astype(bool)
    KPr, KDr = _rows(KP, n).astype(float), _rows(KD, n).astype(float)
    KIr = np.where(on, _rows(KI, n).astype(float), 0.0)
    sections = []
    t = None if t_s is None else _rows(t_s, n).astype(float)
    if notch is not None:
        sec = notch if isinstance(notch, ContinuousSection) else notch_section(*notch)
        sections.append(_expand(spec.discretize(sec, "notch", notch_key, t), n))
    for i, f in enumerate(filters):
        key = filter_keys[i] if filter_keys else f"section '{f.name}'"
        block = filter_blocks[i] if filter_blocks else "filters"
        sections.append(_expand(spec.discretize(f, block, key, t), n))
    return DigitalController(spec.sample_s, spec.integrator, KPr, KIr, KDr, on, tuple(sections),
                             spec.compute_delay_s, t)


def _expand(sec: DiscreteSection, n: int) -> DiscreteSection:
    if sec.n == n:
        return sec
    if sec.n != 1:
        raise ValueError(f"section '{sec.name}' has {sec.n} rows, expected {n} or 1")
    return DiscreteSection(np.repeat(sec.beta, n, axis=0), np.repeat(sec.alpha, n, axis=0), sec.order, sec.name,
                           sec.sample_s, sec.method)


def chain_arguments(chain) -> dict:
    """The keyword arguments of :func:`build_digital_controller` for a project's filter chain (a
    :class:`~gcs_core.model.filters.FilterChain`, or None): ``filters`` its continuous sections
    in chain order, ``filter_blocks`` the ``discretization`` block of each (:func:`~.spec.section_block`:
    "notch" for a notch, "filters" for the other types) and ``filter_keys`` the project key an
    out-of-range centre frequency is reported under (:func:`~.spec.section_key`)."""
    if chain is None or chain.K == 0:
        return {}
    return {"filters": chain.continuous_sections(), "filter_blocks": tuple(section_block(t) for t in chain.types),
            "filter_keys": tuple(section_key(k, t) for k, t in enumerate(chain.types))}
