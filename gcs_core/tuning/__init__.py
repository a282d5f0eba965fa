"""The tuner (``gcs tune``, the app's Tune button; ``docs/tuning.md``): searches Q/R, the design
instant and the filter parameters a project marks tunable for a design that meets every
requirement.

* :mod:`.space` the searched parameters and their ranges;
* :mod:`.objective` every requirement as a signed slack, the violation, the "bounded by" rows;
* :mod:`.evaluate` one design (fast or full);
* :mod:`.search` :func:`tune`, :class:`TuneResult`, :class:`TuneProgress`.
"""

from .evaluate import Evaluation, evaluate
from .objective import BoundingRequirement
from .search import TuneProgress, TuneResult, tune
from .space import SearchParameter, SearchSpace, search_space

__all__ = ["tune", "TuneResult", "TuneProgress", "BoundingRequirement", "Evaluation", "evaluate",
           "SearchParameter", "SearchSpace", "search_space"]
