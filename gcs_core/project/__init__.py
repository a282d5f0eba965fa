"""Project files (JSON, ``schema_version: 1``), documented in ``docs/project-format.md``."""

from .model import (
    ActuatorSpec,
    AnalysisSpec,
    ModeDispersionSpec,
    NotchSpec,
    Project,
    Requirements,
    SecondOrderSpec,
    load_project,
    loads_project,
    parse_project,
    save_project,
    validate_project_data,
)

__all__ = [
    "ActuatorSpec",
    "AnalysisSpec",
    "ModeDispersionSpec",
    "NotchSpec",
    "Project",
    "Requirements",
    "SecondOrderSpec",
    "load_project",
    "loads_project",
    "parse_project",
    "save_project",
    "validate_project_data",
]
