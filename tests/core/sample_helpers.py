"""The shipped samples as their v1 form gives them: the first filter section only (the notch of
schema_version 1) with the v1 samples' LQ weights (Q [0.1, 1, 0.2], R 0.4, max Qα), without the
tuner's ``tune`` ranges and without the gain-hold window.  The
shipped files add the sections, ranges and window of the tuned design loop (``docs/tuning.md``,
``docs/sample-vehicle.md`` § 6b); tests written against the one-notch chain use this form."""

from __future__ import annotations

import json

from gcs_core.project import parse_project
from gcs_core.samples import sample_path


#: The LQ weights of the v1 samples (the one-notch chain's known cases were computed with them).
V1_LQ = {"Q": [0.1, 1.0, 0.2], "R": 0.4, "design_time": "max_qalpha"}


def untuned(value):
    """A parameter without its ``tune`` range (a tracking ratio's too)."""
    if isinstance(value, dict) and "tune" in value:
        return value["value"]
    if isinstance(value, dict) and "track_mode" in value:
        return {k: untuned(v) for k, v in value.items()}
    return value


def one_notch_data(name: str) -> dict:
    """The sample's dict with its first section only, untuned."""
    data = json.loads(sample_path(name).read_text(encoding="utf-8"))
    data["filters"] = [{k: untuned(v) for k, v in data["filters"][0].items()}]
    data["schedule"].pop("gain_hold", None)
    data["lq"] = dict(V1_LQ)
    return data


def one_notch_project(name: str):
    return parse_project(one_notch_data(name), path=sample_path(name))
