"""``gcs analyze PROJECT --out DIR``: GCS step 3, stability over the whole flight."""

from __future__ import annotations

import io

import numpy as np

from pathlib import Path

from .common import add_out_arg, add_project_arg, add_strict_arg, info, open_project, output_set, write_frame, write_json

__all__ = ["register", "write_stability_outputs", "limit_cycle_report"]


def register(sub):
    p = sub.add_parser(
        "analyze",
        help="stability of the detailed loop at every instant (GCS step 3)",
        description="Design (steps 1-2), then analyse the detailed loop at every schedule instant: "
        "closed-loop poles, every -180 deg and 0 dB crossing, stability-interval gain margins, phase "
        "and delay margins, flex-mode figures, limit cycles of the nozzle nonlinearities, time-shift "
        "and dispersion cases.  Writes the design files plus stability.csv, crossings.csv, loops.npz, "
        "nichols.npz, limit_cycles.json and (when the project has cases) robustness.csv, all at once: "
        "on any error the previous files stay.",
    )
    add_project_arg(p)
    add_out_arg(p)
    add_strict_arg(p, "a requirement fails at some instant (nominal case)")
    p.set_defaults(func=run)


def _write_npz(path, arrays: dict):
    from ..io_utils import atomic_write_bytes

    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)
    atomic_write_bytes(path, buf.getvalue())


def limit_cycle_report(st, design_result) -> dict:
    """``limit_cycles.json``: the −1/N(A) loci, every predicted limit cycle, and the ones at the
    design instant and at the flight events (nearest schedule instant)."""
    lcs = [c.to_dict() for c in st.limit_cycles]
    chosen = {"design": float(design_result.lq.t_design_s)}
    for e in design_result.events:
        chosen[e.name] = float(e.t_s)
    at = {}
    for name, t in chosen.items():
        ti = float(st.t_s[int(np.argmin(np.abs(st.t_s - t)))])
        at[name] = {"t_s": ti, "limit_cycles": [c for c in lcs if c["t_s"] == ti]}
    nich = st.nichols()
    loci = {k: {"amplitude_deg": v[0].tolist(), "gain_db": v[1].tolist(), "phase_deg": v[2].tolist()}
            for k, v in nich.loci.items()}
    return {"convention": "L(jw) = -1/N(A); A is the amplitude at the nozzle nonlinearity input",
            "loci": loci, "at_chosen_instants": at, "all": lcs}


def write_stability_outputs(st, design_result, out, robustness=None):
    """Write the step-3 files of a :class:`~gcs_core.stability.StabilityResult` into ``out``."""
    write_frame(out / "stability.csv", st.to_pandas())
    cr = st.crossings
    import pandas as pd

    write_frame(out / "crossings.csv", pd.concat([cr.phase.to_pandas(), cr.gain.to_pandas()],
                                                 ignore_index=True).sort_values(["t_s", "omega_rad_s"]))
    _write_npz(out / "loops.npz", st.loops_arrays())
    nich = st.nichols()
    _write_npz(out / "nichols.npz", {"t_s": nich.t_s, "omega": nich.omega, "gain_db": nich.gain_db,
                                     "phase_deg": nich.phase_deg})
    write_json(out / "limit_cycles.json", limit_cycle_report(st, design_result))
    if robustness is not None and robustness.cases:
        write_frame(out / "robustness.csv", robustness.to_pandas())
        write_frame(out / "robustness_summary.csv", robustness.summary_frame())


def run(args) -> int:
    from ..cli import EXIT_REQUIREMENT
    from ..pipeline import design
    from ..stability import analyze_with_robustness
    from .design_cmd import design_lines, write_design_outputs

    project = open_project(args.project)
    design_result = design(project)
    st, rob = analyze_with_robustness(design_result)
    out = Path(args.out)
    with output_set(args.out, "analyze", design_result) as stage:
        write_design_outputs(design_result, stage)
        write_stability_outputs(st, design_result, stage, rob)
    if design_result.gains_from_table:
        info(design_lines(design_result)[1])
    for w in st.warnings:
        info(f"warning: {w}")
    info(f"{project.name}: {st.summary()} -> {out}")
    if st.discrete is not None:
        info(f"{project.name}: {st.discrete.summary()}")
    for c, r in zip(rob.cases, rob.results):
        info(f"  case {c.name}: {r.summary()}")
    if args.strict and not st.passed:
        return EXIT_REQUIREMENT
    return 0
