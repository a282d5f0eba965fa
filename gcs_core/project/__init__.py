"""Project files (JSON, ``schema_version: 2``; older versions are migrated), documented in ``docs/project-format.md``."""

from .model import (
    ActuatorSpec,
    AnalysisSpec,
    ModeDispersionSpec,
    SectionSpec,
    migrate_project_data,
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
    "SectionSpec",
    "migrate_project_data",
    "Project",
    "Requirements",
    "SecondOrderSpec",
    "load_project",
    "loads_project",
    "parse_project",
    "save_project",
    "validate_project_data",
]
