"""Statistical (Monte Carlo) simulation of a design (``docs/montecarlo.md``, ``gcs montecarlo``).

* :mod:`.spec` the project's ``montecarlo`` section and the seeded, per-run dispersion sampling;
* :mod:`.runs` one chunk of runs: dispersed batched simulation, indexes, dispersed margins;
* :mod:`.engine` execution (in-process, local processes, Dask), chunk files, cancel/resume,
  the summary, replay of one run;
* :mod:`.stats` statistics, the Wilson interval, histogram bins, histogram and scatter data;
* :mod:`.columns` units and labels of the result columns.

>>> from gcs_core import load_project
>>> from gcs_core.montecarlo import run_montecarlo, replay
>>> project = load_project("sample_projects/vls_pitch.json")
>>> mc = run_montecarlo(project, runs=50, out="mc")
>>> mc.summary["probabilities"]["all"], mc.histogram("max_nozzle_deg").counts
>>> replay(project, mc.summary["worst_cases"]["max_nozzle_deg"][0]["run"]).to_pandas()
"""

from .engine import (ENV_SCHEDULER, MonteCarloResult, ReplayResult, load_results, replay, run_montecarlo,
                     summarize)
from .runs import (ChunkTask, batch_runs, dispersed_margins, run_bytes, run_chunk, runset_for, select_scenario,
                   simulate_chunk, simulate_runs)
from .columns import column_label, column_unit, display_unit
from .spec import (DISPERSIONS, SUGGESTED_DISPERSIONS, Dispersion, Distribution, MonteCarloSpec, montecarlo_settings,
                   parse_spec, run_seeds, sample_runs)
from .stats import (HistogramData, ScatterData, column_statistics, histogram_bins, histogram_data, scatter_data,
                    wilson_interval)

__all__ = ["run_montecarlo", "replay", "summarize", "load_results", "MonteCarloResult", "ReplayResult",
           "ENV_SCHEDULER", "ChunkTask", "run_chunk", "simulate_runs", "simulate_chunk", "batch_runs", "run_bytes",
           "dispersed_margins", "runset_for",
           "select_scenario", "DISPERSIONS", "SUGGESTED_DISPERSIONS", "Dispersion", "Distribution",
           "MonteCarloSpec", "montecarlo_settings", "parse_spec", "run_seeds", "sample_runs", "HistogramData",
           "ScatterData", "column_statistics", "histogram_bins", "histogram_data", "scatter_data",
           "wilson_interval", "column_unit", "display_unit", "column_label"]
