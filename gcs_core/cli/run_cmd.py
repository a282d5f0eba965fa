"""``gcs run PROJECT --out DIR``: design, stability analysis and simulation in one go."""

from __future__ import annotations

from pathlib import Path

from .common import add_out_arg, add_project_arg, add_strict_arg, info, open_project, output_set, progress

__all__ = ["register", "write_run_reports"]


def register(sub):
    p = sub.add_parser(
        "run",
        help="design + analyze + simulate in one go (GCS steps 1-4)",
        description="Design (steps 1-2), stability analysis (step 3) and simulation "
        "of every scenario (step 4).  Writes the files of 'gcs design', 'gcs analyze' and "
        "'gcs simulate' into one folder, plus report.html and report.pdf, all at once: on any error "
        "the previous files stay.",
    )
    add_project_arg(p)
    add_out_arg(p)
    add_strict_arg(p, "a stability or performance requirement is not met")
    p.set_defaults(func=run)


def write_run_reports(bundle: dict, out, args) -> list:
    """Write ``report.html`` and ``report.pdf`` of a ``gcs run`` into ``out``.

    ``bundle`` is ``{"design_result": DesignResult, "stability": StabilityResult | None,
    "simulation": PerformanceResult | None}``; nothing is recomputed.  Returns the paths.
    """
    from ..report import write_reports

    return list(write_reports(bundle, out, compute=False).values())


def run(args) -> int:
    from ..cli import EXIT_REQUIREMENT
    from ..pipeline import design
    from .design_cmd import write_design_outputs
    from .simulate_cmd import performance_lines, warning_lines, write_performance_outputs

    project = open_project(args.project)
    design_result = design(project)
    out = Path(args.out)
    for line in warning_lines(None, design_result.database):
        info(line)
    ok = True
    from ..stability import analyze_with_robustness
    from .analyze_cmd import write_stability_outputs
    from .design_cmd import design_lines

    if design_result.gains_from_table:
        info(design_lines(design_result)[1])
    st, rob = analyze_with_robustness(design_result)
    for w in st.warnings:
        info(f"warning: {w}")
    info(f"{project.name}: {st.summary()}")
    if st.discrete is not None:
        info(f"{project.name}: {st.discrete.summary()}")
    ok &= st.passed
    perf = None
    if project.scenarios:
        from ..simulation import simulate

        perf = simulate(design_result, progress=progress)
        for line in warning_lines(perf):
            info(line)
        info(f"{project.name}: {len(perf.sims)} scenarios, "
             + ("all requirements met" if perf.passed else "requirements NOT met"))
        for line in performance_lines(perf):
            info(line)
        ok &= perf.passed
    else:
        info(f"{project.name}: no scenarios to simulate")
    with output_set(args.out, "run", design_result) as stage:
        write_design_outputs(design_result, stage)
        write_stability_outputs(st, design_result, stage, rob)
        if perf is not None:
            write_performance_outputs(perf, stage)
        write_run_reports({"design_result": design_result, "stability": st, "simulation": perf}, stage, args)
    info(f"outputs -> {out}")
    if args.strict and not ok:
        return EXIT_REQUIREMENT
    return 0
