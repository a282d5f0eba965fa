"""``gcs export PROJECT --format csv|json|mat|c --out DIR``: data files for digital and HIL simulation."""

from __future__ import annotations

from pathlib import Path

from .common import add_out_arg, add_project_arg, info, open_project, output_set

__all__ = ["register"]


def register(sub):
    p = sub.add_parser(
        "export",
        help="gain tables, coefficients, state-space models and filter chain as CSV, JSON, .mat or a C header",
        description="Design the project (GCS steps 1-2) and write, for digital and hardware-in-the-loop "
        "simulation: the gain tables with time and integrator flags, the coefficient tables, the "
        "open-loop state-space models per instant and the filter chain (every section's continuous "
        "coefficients per instant).  Formats: csv "
        "(gain_table.csv, coefficients.csv, database.csv, statespace.csv, filters.csv), json "
        "(gcs_export.json), mat (gcs_export.mat, MATLAB/Simulink structs) and c (gcs_gains.h, "
        "static const tables with an interpolation helper).  With a sampled controller "
        "(controller.sample_s) every format also holds the discrete controller's coefficients per "
        "gain-table row (the gains and every filter section's discrete coefficients), the continuous "
        "parameters of the scheduled sections, and c the reference C99 step gcs_step() "
        "(gcs_controller.h/.c).  See docs/exports.md.",
    )
    add_project_arg(p)
    p.add_argument("--format", default="csv,json,mat,c", metavar="FMT",
                   help="csv, json, mat or c, or several separated by commas (default: all)")
    p.add_argument("--c-type", default="double", choices=("double", "float"),
                   help="arithmetic of the C controller step gcs_step() (projects with controller.sample_s; "
                        "default double)")
    add_out_arg(p)
    p.set_defaults(func=run)


def run(args) -> int:
    from ..export import parse_formats, write_exports
    from ..pipeline import design

    formats = parse_formats(args.format)
    project = open_project(args.project)
    design_result = design(project)
    out = Path(args.out)
    with output_set(args.out, "export", design_result) as stage:
        written = write_exports(design_result, stage, formats, c_real=args.c_type)
    n = sum(len(v) for v in written.values())
    gains = f"; gains: {design_result.gains_used}" if design_result.gains_from_table else ""
    info(f"{project.name}: {n} export file(s) ({', '.join(formats)}), {design_result.gains.t_s.size} instants"
         f"{gains} -> {out}")
    return 0
