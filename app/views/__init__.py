"""One ``pn.viewable.Viewer`` per tab; each reads the session's :class:`~app.state.ProjectState`."""

from .project import ProjectView
from .database import DatabaseView
from .design import DesignControls, DesignView
from .gains import GainsView
from .stability import StabilityView
from .filters import FiltersView
from .performance import PerformanceView
from .montecarlo import MonteCarloView
from .compare import CompareView
from .report import ReportView

__all__ = ["ProjectView", "DatabaseView", "DesignControls", "DesignView", "GainsView", "StabilityView", "FiltersView",
           "PerformanceView", "MonteCarloView", "CompareView", "ReportView"]
