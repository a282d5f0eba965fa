"""GCS step 3: stability of the detailed loop over the whole flight (``docs/stability.md``).

* :func:`analyze` (``analysis.py``): poles, zeros, every crossing, stability-interval gain
  margins, phase and delay margins, flex-mode figures, requirement pass/fail, limit cycles.
* ``fastloop.py`` the fast evaluator of L(jω) and ``loop_kernels.py`` its numba kernels (loop,
  grid, crossings, flex modes); ``grid.py`` adaptive frequency grid; ``margins.py`` crossings and
  margins; ``flex.py`` flex-mode figures and classes; ``nyquist.py`` the Nyquist count of the
  exact-delay loop and ``verdict.py`` the Padé order of the verdict; ``charpoly.py``
  characteristic polynomials and ``polyroots.py`` their numba root finder; ``poles.py`` stacked
  closed-loop poles and loop zeros; ``rootlocus.py``;
  ``robustness.py`` time shifts and dispersions; ``describing.py`` describing functions and
  limit cycles; ``discrete.py`` the sampled-data analysis (``controller.sample_s``),
  ``discrete_loop.py`` the sampled loop L(z) and ``discrete_kernels.py`` its evaluator kernel.
  The kernels run on the threads of ``gcs_core.threads``.
"""

from .analysis import NicholsData, StabilityResult, analyze, analyze_model
from .describing import LimitCycle, backlash_df, dead_zone_df, saturation_df
from .discrete import DiscreteStabilityResult, analyze_discrete
from .margins import CrossingTable, Crossings
from .robustness import RobustnessResult, analyze_with_robustness, robustness_cases, run_robustness
from .rootlocus import RootLocus, root_locus

__all__ = ["analyze", "analyze_model", "StabilityResult", "NicholsData", "CrossingTable", "Crossings",
           "LimitCycle", "saturation_df", "dead_zone_df", "backlash_df", "RootLocus", "root_locus",
           "RobustnessResult", "robustness_cases", "run_robustness", "analyze_with_robustness", "analyze_discrete",
           "DiscreteStabilityResult"]
