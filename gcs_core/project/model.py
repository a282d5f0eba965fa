"""The project: a validated JSON document plus typed views of its parts.

The JSON dict is the source of truth (so a load followed by a save gives the same
file); typed, SI-unit views (:class:`ActuatorSpec`, …) are derived from it.
"""

from __future__ import annotations

import copy
import json
from dataclasses import dataclass, field, replace
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import InputError
from ..io_utils import InputFile, atomic_write_text, dump_json, input_file, loads_json_strict, read_input_bytes
from ..tables import did_you_mean
from .filters import SectionSpec, check_keys, notch_to_section, parse_filters

__all__ = [
    "Project",
    "load_project",
    "parse_project",
    "save_project",
    "validate_project_data",
    "ActuatorSpec",
    "SecondOrderSpec",
    "SectionSpec",
    "migrate_project_data",
    "AnalysisSpec",
    "ModeDispersionSpec",
    "Requirements",
]

#: The schema_version this reader writes; it reads every older one (:func:`migrate_project_data`).
SCHEMA_VERSION = 2
#: Keys of the schema_version 1 ``notch`` object (migrated to a ``filters`` section).
_V1_NOTCH_KEYS = ("omega_rad_s", "zeta_zero", "zeta_pole", "track_bending_mode", "tracking_ratio")


@lru_cache(maxsize=1)
def _schema() -> dict:
    return json.loads((Path(__file__).resolve().parent.parent / "schema" / "project.schema.json")
                      .read_text(encoding="utf-8"))


def _resolve_ref(schema, node):
    while isinstance(node, dict) and "$ref" in node:
        name = node["$ref"].split("/")[-1]
        node = schema["$defs"][name]
    return node


def _subschema(path) -> dict | None:
    """The schema object that validates the dict at ``path`` (keys and indices)."""
    schema = _schema()
    node = schema
    for p in path:
        node = _resolve_ref(schema, node)
        if isinstance(p, int):
            node = node.get("items", {})
        else:
            props = node.get("properties")
            if props is None:
                for alt in node.get("oneOf", []):
                    alt = _resolve_ref(schema, alt)
                    if "properties" in alt:
                        props = alt["properties"]
                        break
            if props is None or p not in props:
                return None
            node = props[p]
    node = _resolve_ref(schema, node)
    for alt in node.get("oneOf", []) if isinstance(node, dict) else []:
        alt = _resolve_ref(schema, alt)
        if "properties" in alt:
            return alt
    return node


def _dotted(path) -> str:
    out = ""
    for p in path:
        out += f"[{p}]" if isinstance(p, int) else (f".{p}" if out else str(p))
    return out


def migrate_project_data(data: Any, source: str = "project") -> Any:
    """The project dict at the current :data:`SCHEMA_VERSION`: ``data`` itself when it is already
    current (or not a dict: the validation says what is wrong), else a migrated deep copy.

    The rule (``docs/project-format.md`` § schema versions): every older version is read and
    migrated, a newer one is refused with one line.  1 → 2: the ``notch`` object becomes the
    one ``notch`` section named ``"notch"`` of ``filters`` (:func:`.filters.notch_to_section`);
    results are identical.  A schema_version 2 file with ``notch`` is refused."""
    if not isinstance(data, dict):
        return data
    v = data.get("schema_version")
    if isinstance(v, bool) or not isinstance(v, int):
        raise InputError(f"schema_version must be an integer (1 to {SCHEMA_VERSION}), got {v!r}", source=source,
                         key="key 'schema_version'")
    if v > SCHEMA_VERSION:
        raise InputError(f"schema_version {v} is newer than this version of GCS Studio reads (1 to "
                         f"{SCHEMA_VERSION}); update GCS Studio", source=source, key="key 'schema_version'")
    if v < 1:
        raise InputError(f"unsupported schema_version {v}; valid versions are 1 to {SCHEMA_VERSION}",
                         source=source, key="key 'schema_version'")
    if v == SCHEMA_VERSION:
        if "notch" in data:
            raise InputError("`notch` is schema_version 1; use `filters` (a list of sections, "
                             "docs/project-format.md § filters)", source=source, key="key 'notch'")
        return data
    out = copy.deepcopy(data)
    if "filters" in out:
        raise InputError("`filters` is schema_version 2; set schema_version to 2 (and drop `notch`)",
                         source=source, key="key 'filters'")
    migrated = {}
    for k, val in out.items():  # `filters` where `notch` was, in the key order of the file
        if k == "notch":
            migrated["filters"] = [] if val is None else [notch_to_section(_check_v1_notch(val, source))]
        else:
            migrated[k] = val
    migrated["schema_version"] = SCHEMA_VERSION
    return migrated


def _check_v1_notch(notch, source) -> dict:
    """The schema_version 1 ``notch`` object, checked with its own keys in the messages."""
    if not isinstance(notch, dict):
        raise InputError(f"must be an object or null, got {json.dumps(notch)[:60]}", source=source,
                         key="key 'notch'")
    check_keys(notch, _V1_NOTCH_KEYS, source, "notch")
    for k in _V1_NOTCH_KEYS:
        if k not in notch:
            if k in ("track_bending_mode", "tracking_ratio"):
                continue
            raise InputError(f"needs '{k}'", source=source, key="key 'notch'")
        v = notch[k]
        if k == "track_bending_mode":
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise InputError(f"must be a bending mode index ≥ 1, got {v!r}", source=source,
                                 key="key 'notch.track_bending_mode'")
        elif isinstance(v, bool) or not isinstance(v, (int, float)) or not v > 0:
            raise InputError(f"must be a number > 0, got {v!r}", source=source, key=f"key 'notch.{k}'")
    if not notch["zeta_zero"] < notch["zeta_pole"]:
        raise InputError("a notch needs zeta_zero < zeta_pole", source=source, key="key 'notch.zeta_zero'")
    return notch


def validate_project_data(data: Any, source: str = "project") -> None:
    """Check a project dict against the JSON Schema and the rules the schema cannot say.

    An older schema_version is checked in its migrated form (:func:`migrate_project_data`).
    Raises :class:`InputError` with the file, the dotted key and what is wrong, including a
    "did you mean" hint for unknown keys.
    """
    import jsonschema

    if not isinstance(data, dict):
        raise InputError("a project file must hold a JSON object", source=source)
    _check_finite(data, [], source)
    data = migrate_project_data(data, source)
    # Unknown keys first, with a hint: walk the document along the schema.
    _check_unknown_keys(data, [], source)
    _check_controller(data, source)
    parse_filters(data.get("filters"), source)
    validator = jsonschema.Draft202012Validator(_schema())
    errors = sorted(validator.iter_errors(data), key=lambda e: (len(e.absolute_path), str(e.absolute_path)))
    if errors:
        err = jsonschema.exceptions.best_match(errors)
        key = _dotted(err.absolute_path) or "(top level)"
        msg = err.message
        if err.validator == "oneOf" and list(err.absolute_path) == ["database"]:
            msg = "give exactly one of 'coefficients' (a CSV), 'physical' (a folder) or 'mat' (a .mat file)"
        elif err.validator in ("oneOf", "anyOf"):
            msg = f"{json.dumps(err.instance)[:60]} is not valid here"
        raise InputError(msg, source=source, key=f"key '{key}'")
    _semantic_checks(data, source)


def _check_finite(node, path, source):
    """Refuse NaN and ±Infinity anywhere in a project dict (one built in Python or edited in
    the app; a project file cannot hold them: :func:`loads_project` refuses them), naming the key."""
    if isinstance(node, float):
        if not np.isfinite(node):
            raise InputError(f"{node!r} is not a finite number", source=source,
                             key=f"key '{_dotted(path) or '(top level)'}'")
    elif isinstance(node, dict):
        for k, v in node.items():
            _check_finite(v, path + [k], source)
    elif isinstance(node, (list, tuple)):
        for i, v in enumerate(node):
            _check_finite(v, path + [i], source)


#: Top-level keys whose values have their own checker, run before the schema (one-line messages
#: per key): ``filters`` (:func:`.filters.parse_filters`).
_OWN_CHECKER = ("filters",)


def _check_unknown_keys(node, path, source):
    if len(path) == 1 and path[0] in _OWN_CHECKER:
        return
    if isinstance(node, dict):
        sub = _subschema(path)
        if sub is not None and sub.get("additionalProperties") is False and "properties" in sub:
            valid = list(sub["properties"])
            for k in node:
                if k not in valid:
                    raise InputError(
                        f"unknown key{did_you_mean(k, valid)}; valid keys here are {', '.join(valid)}",
                        source=source, key=f"key '{_dotted(path + [k])}'")
        for k, v in node.items():
            if sub is not None and k in (sub.get("properties") or {}):
                _check_unknown_keys(v, path + [k], source)
    elif isinstance(node, list):
        sub = _subschema(path)
        if sub is not None and isinstance(sub.get("items"), dict):
            for i, v in enumerate(node):
                _check_unknown_keys(v, path + [i], source)


def _check_controller(data, source):
    """The ``controller`` key through :func:`gcs_core.digital.parse_digital_controller`, before
    the schema, so that each bad value gets its one-line message naming the key (with a
    "did you mean" hint) rather than the schema's generic one."""
    from ..digital.spec import parse_digital_controller

    parse_digital_controller(data.get("controller"), source)


def _check_mappings(data, source):
    """Grammar and keys of the ``mapping`` entries (``docs/project-format.md``), checked with the
    project so that the errors name its file and key, before any ``.mat`` file is opened."""
    from ..database.coefficients import REQUIRED
    from ..database.matfile import is_coefficient_key, parse_mapping
    from ..design.heritage import GAIN_TABLE_KEYS

    mat = data["database"].get("mat")
    if mat is not None and "mapping" in mat:
        parse_mapping(mat["mapping"], valid=is_coefficient_key, required=REQUIRED, source=source,
                      key="database.mat.mapping")
    gains = data.get("gains")
    if gains is not None and "mapping" in gains:
        preset = "gcs_export" if str(gains["table"]).lower().endswith(".mat") else None
        parse_mapping(gains["mapping"], valid=GAIN_TABLE_KEYS, required=("t_s", "KP", "KD"), source=source,
                      key="gains.mapping", preset=preset)


def _semantic_checks(data, source):
    from ..design.weights import check_lq_weights

    _check_mappings(data, source)
    sch = data["schedule"]
    if not sch["t_end_s"] > sch["t_start_s"]:
        raise InputError(f"must be greater than schedule.t_start_s ({sch['t_start_s']:g})", source=source,
                         key="key 'schedule.t_end_s'")
    for what in ("integrator_off", "gain_hold"):
        for i, w in enumerate(sch.get(what, [])):
            if isinstance(w, dict):  # event-relative: resolved against the events by the design
                continue
            t0, t1 = w
            if t1 < t0:
                raise InputError(f"window [{t0:g}, {t1:g}] ends before it starts", source=source,
                                 key=f"key 'schedule.{what}[{i}]'")
    check_lq_weights(data["lq"], source=source)
    req = data.get("requirements") or {}
    if "rise_time_s" in req and not req["rise_time_s"][0] < req["rise_time_s"][1]:
        raise InputError("must be [t_min, t_max] with t_min < t_max", source=source,
                         key="key 'requirements.rise_time_s'")
    _check_mode_dispersions((data.get("analysis") or {}).get("mode_dispersions", ()), source)
    names = set()
    for i, sc in enumerate(data.get("scenarios", [])):
        k = f"scenarios[{i}]"
        if sc["name"] in names:
            raise InputError(f"duplicate scenario name '{sc['name']}'", source=source, key=f"key '{k}.name'")
        names.add(sc["name"])
        frozen = "frozen_time_s" in sc
        if frozen and ("t_start_s" in sc or "t_end_s" in sc):
            raise InputError("give either frozen_time_s with duration_s, or t_start_s and t_end_s",
                             source=source, key=f"key '{k}'")
        if frozen and "duration_s" not in sc:
            raise InputError("frozen_time_s needs duration_s", source=source, key=f"key '{k}.duration_s'")
        if not frozen and ("t_start_s" not in sc or "t_end_s" not in sc):
            raise InputError("needs t_start_s and t_end_s (or frozen_time_s with duration_s)",
                             source=source, key=f"key '{k}'")
        if not frozen and not sc["t_end_s"] > sc["t_start_s"]:
            raise InputError("t_end_s must be greater than t_start_s", source=source, key=f"key '{k}.t_end_s'")


def _mode_dispersion(i: int, d: dict) -> ModeDispersionSpec:
    """The typed view of entry ``i`` of ``analysis.mode_dispersions`` (validated)."""
    f = d.get("frequency_pct", 0.0)
    lo, hi = (-float(f), float(f)) if isinstance(f, (int, float)) else (float(f[0]), float(f[1]))
    rng = {k: tuple(float(x) for x in d.get(f"{k}_factor", (1.0, 1.0))) for k in ("damping", "slope", "gain")}
    return ModeDispersionSpec(int(d["mode"]), (1.0 + lo / 100.0, 1.0 + hi / 100.0), index=i, **rng)


def _check_mode_dispersions(entries, source):
    """min ≤ max in every range, frequency above −100 %, damping factors > 0, slope and gain
    factors ≥ 0, one entry per mode (the mode index is checked against the database by the
    analysis, ``stability.flex_dispersion``)."""
    seen = {}
    for i, d in enumerate(entries):
        k = f"analysis.mode_dispersions[{i}]"
        if d["mode"] in seen:
            raise InputError(f"mode {d['mode']} already has a box (entry {seen[d['mode']]}); give one entry per mode",
                             source=source, key=f"key '{k}.mode'")
        seen[d["mode"]] = i
        f = d.get("frequency_pct")
        if isinstance(f, list):
            if not f[0] <= f[1]:
                raise InputError(f"[min, max] = [{f[0]:g}, {f[1]:g}] has min > max", source=source,
                                 key=f"key '{k}.frequency_pct'")
            if not f[0] > -100.0:
                raise InputError(f"{f[0]:g} % would put the mode at or below 0 rad/s; the smallest shift must "
                                 "be above -100 %", source=source, key=f"key '{k}.frequency_pct'")
        elif f is not None and not f < 100.0:
            raise InputError(f"±{f:g} % would put the mode at or below 0 rad/s; give less than 100 %",
                             source=source, key=f"key '{k}.frequency_pct'")
        for name, strict in (("damping_factor", True), ("slope_factor", False), ("gain_factor", False)):
            r = d.get(name)
            if r is None:
                continue
            if not r[0] <= r[1]:
                raise InputError(f"[min, max] = [{r[0]:g}, {r[1]:g}] has min > max", source=source,
                                 key=f"key '{k}.{name}'")
            if (r[0] <= 0.0) if strict else (r[0] < 0.0):
                raise InputError(f"factor {r[0]:g} must be {'> 0' if strict else '≥ 0'} (a factor on the mode's "
                                 f"{name.split('_')[0]})", source=source, key=f"key '{k}.{name}'")


# --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class SecondOrderSpec:
    """ω²/(s² + 2ζωs + ω²): ``omega`` [rad/s], ``zeta``."""

    omega: float
    zeta: float


@dataclass(frozen=True)
class ActuatorSpec:
    """Nozzle actuator: 2nd order ``omega`` [rad/s], ``zeta``, pure delay ``delay`` [s],
    limits ``max_deflection`` [rad] and ``max_rate`` [rad/s], ``backlash`` and ``dead_zone`` [rad]."""

    omega: float
    zeta: float
    delay: float = 0.0
    max_deflection: float = np.deg2rad(3.0)
    max_rate: float = np.inf
    backlash: float = 0.0
    dead_zone: float = 0.0


@dataclass(frozen=True)
class ModeDispersionSpec:
    """The uncertainty box of one bending mode (``analysis.mode_dispersions`` entry): ``mode``
    (1-based index in the database) and (min, max) factors on its frequency ωᵢ, damping ζᵢ, both
    slopes σᵢ, σ'ᵢ (the rate gyro and the attitude sensor, co-located) and modal gain kᵢ; (1, 1)
    where the entry does not disperse that parameter.  ``frequency_pct`` ±p or [lo, hi] % is
    stored as the factors (1 + lo/100, 1 + hi/100)."""

    mode: int
    frequency: tuple[float, float] = (1.0, 1.0)
    damping: tuple[float, float] = (1.0, 1.0)
    slope: tuple[float, float] = (1.0, 1.0)
    gain: tuple[float, float] = (1.0, 1.0)
    #: the entry's index in ``analysis.mode_dispersions`` (for error messages)
    index: int = 0

    @property
    def empty(self) -> bool:
        """True when the box is the nominal point (every range (1, 1))."""
        return all(r == (1.0, 1.0) for r in (self.frequency, self.damping, self.slope, self.gain))


@dataclass(frozen=True)
class AnalysisSpec:
    """Options of the stability analysis (``analysis`` key)."""

    plant: str = "detailed"
    bending_modes: bool = True
    pade_order: int = 2
    min_velocity: float = 10.0
    time_shifts: tuple[float, ...] = ()
    dispersions: tuple[dict, ...] = ()
    frequency_range: tuple[float, float] | None = None
    mode_dispersions: tuple[ModeDispersionSpec, ...] = ()


@dataclass(frozen=True)
class Requirements:
    """Requirements; ``None`` means not required.  Units as in the key names."""

    gm_low_db: float | None = None
    gm_high_db: float | None = None
    pm_deg: float | None = None
    delay_margin_s: float | None = None
    flex_gain_db: float | None = None
    flex_pm_deg: float | None = None
    rise_time_s: tuple[float, float] | None = None
    overshoot_pct: float | None = None
    settling_time_s: float | None = None
    nozzle_max_deg: float | None = None
    max_attitude_error_deg: float | None = None


@dataclass(frozen=True)
class Project:
    """A loaded project.

    ``data`` is the validated JSON dict (do not mutate it: use :meth:`updated`);
    ``path`` the file it came from (``None`` for a new or uploaded project); ``base_dir``
    the folder relative paths are resolved against.  ``origin`` is the
    :class:`~gcs_core.io_utils.InputFile` of the bytes it was parsed from (a file or an upload;
    ``None`` for a project built in memory) and ``origin_json_sha256`` the SHA-256 of its
    canonical JSON then, so :attr:`modified` tells whether ``data`` still is what was read.
    """

    data: dict
    path: Path | None = None
    base_dir: Path = field(default_factory=Path.cwd)
    strict_paths: bool = False
    origin: InputFile | None = None
    origin_json_sha256: str | None = None

    # -- identity --------------------------------------------------------------------------
    @property
    def name(self) -> str:
        return self.data["name"]

    @property
    def plane(self) -> str:
        return self.data["plane"]

    @property
    def source(self) -> str:
        return self.path.name if self.path else "project"

    def to_json(self) -> str:
        return dump_json(self.data)

    @property
    def modified(self) -> bool:
        """True when ``data`` differs from what was read from :attr:`origin` (edited since, in
        the app or through :meth:`updated`); False for an unchanged or an in-memory project."""
        if self.origin is None or self.origin_json_sha256 is None:
            return False
        return input_file("", self.to_json()).sha256 != self.origin_json_sha256

    def input_files(self) -> tuple[InputFile, ...]:
        """The project's rows of the report's input hashes: the file (or upload) as it was read
        when the project is unchanged; otherwise the canonical JSON actually used, marked as
        modified, followed by the file as it was read."""
        used = input_file("(canonical JSON, no file)", self.to_json(), "project")
        if self.origin is None:
            return (used,)
        if not self.modified:
            return (self.origin,)
        return (InputFile(f"(canonical JSON, modified since {self.origin.name} was read)", used.sha256,
                          used.n_bytes, "project"),
                InputFile(self.origin.name, self.origin.sha256, self.origin.n_bytes, "project as read"))

    def updated(self, dotted_key: str, value) -> "Project":
        """A validated copy with ``dotted_key`` (e.g. ``"lq.R"``) set to ``value``."""
        data = copy.deepcopy(self.data)
        node = data
        parts = dotted_key.split(".")
        for p in parts[:-1]:
            node = node.setdefault(p, {})
        node[parts[-1]] = value
        new = parse_project(data, path=self.path, base_dir=self.base_dir, strict_paths=self.strict_paths)
        return replace(new, origin=self.origin, origin_json_sha256=self.origin_json_sha256)

    # -- paths -----------------------------------------------------------------------------
    def resolve(self, rel: str, key: str) -> Path:
        """Resolve a path of the project relative to its folder.

        With ``strict_paths`` (the app on a server) only files under the project folder or
        the sample projects are allowed: no absolute paths, no ``..`` escapes.
        """
        from ..samples import samples_dir

        p = Path(rel)
        if self.strict_paths and (p.is_absolute() or ".." in p.parts):
            raise InputError("absolute paths and '..' are not allowed on a server; use a path "
                             "inside the project folder", source=self.source, key=f"key '{key}'")
        full = (self.base_dir / p).resolve()
        if self.strict_paths:
            roots = [self.base_dir.resolve(), samples_dir().resolve()]
            if not any(full == r or r in full.parents for r in roots):
                raise InputError("the path leaves the project folder", source=self.source,
                                 key=f"key '{key}'")
        return full

    # -- typed views (SI units) --------------------------------------------------------------
    @property
    def actuator(self) -> ActuatorSpec | None:
        a = self.data.get("actuator")
        if a is None:
            return None
        return ActuatorSpec(
            omega=float(a["omega_rad_s"]), zeta=float(a["zeta"]), delay=float(a.get("delay_s", 0.0)),
            max_deflection=float(np.deg2rad(a.get("max_deflection_deg", 3.0))),
            max_rate=float(np.deg2rad(a["max_rate_deg_s"])) if "max_rate_deg_s" in a else np.inf,
            backlash=float(np.deg2rad(a.get("backlash_deg", 0.0))),
            dead_zone=float(np.deg2rad(a.get("dead_zone_deg", 0.0))),
        )

    @property
    def max_deflection_rad(self) -> float:
        a = self.actuator
        return a.max_deflection if a is not None else float(np.deg2rad(3.0))

    @property
    def rate_gyro(self) -> SecondOrderSpec | None:
        g = (self.data.get("sensors") or {}).get("rate_gyro")
        return None if g is None else SecondOrderSpec(float(g["omega_rad_s"]), float(g["zeta"]))

    @property
    def filters(self) -> tuple[SectionSpec, ...]:
        """The flight software's filter sections, in the order they run (``filters`` key, checked);
        the chain at the flight instants is :func:`gcs_core.model.filters.filter_chain`."""
        return parse_filters(self.data.get("filters"), self.source)

    @property
    def analysis(self) -> AnalysisSpec:
        a = self.data.get("analysis") or {}
        fr = a.get("frequency_range_rad_s")
        return AnalysisSpec(
            plant=a.get("plant", "detailed"), bending_modes=bool(a.get("bending_modes", True)),
            pade_order=int(a.get("pade_order", 2)), min_velocity=float(a.get("min_velocity_mps", 10.0)),
            time_shifts=tuple(float(x) for x in a.get("time_shifts_s", ())),
            dispersions=tuple(a.get("dispersions", ())),
            frequency_range=(float(fr[0]), float(fr[1])) if fr else None,
            mode_dispersions=tuple(_mode_dispersion(i, d) for i, d in enumerate(a.get("mode_dispersions", ()))),
        )

    @property
    def requirements(self) -> Requirements:
        r = dict(self.data.get("requirements") or {})
        if "rise_time_s" in r:
            r["rise_time_s"] = tuple(r["rise_time_s"])
        return Requirements(**r)

    @property
    def controller_sample_s(self) -> float | None:
        return (self.data.get("controller") or {}).get("sample_s")

    @property
    def digital_controller(self):
        """The parsed ``controller`` key (:class:`gcs_core.digital.DigitalControllerSpec`), or
        None for a continuous controller (no ``controller.sample_s``)."""
        from ..digital.spec import parse_digital_controller

        return parse_digital_controller(self.data.get("controller"), self.source)

    @property
    def scenarios(self) -> list[dict]:
        return list(self.data.get("scenarios", []))


def parse_project(data: dict, path: Path | None = None, base_dir: Path | None = None,
                  strict_paths: bool = False) -> Project:
    """Validate a project dict and wrap it in a :class:`Project` (an older schema_version is
    migrated: :func:`migrate_project_data`; ``data`` is then a migrated copy)."""
    source = Path(path).name if path else "project"
    validate_project_data(data, source=source)
    data = migrate_project_data(data, source)
    base = Path(base_dir) if base_dir is not None else (Path(path).resolve().parent if path else Path.cwd())
    return Project(data=data, path=Path(path) if path else None, base_dir=base, strict_paths=strict_paths)


def load_project(path, strict_paths: bool = False) -> Project:
    """Read and validate a project file.  Relative paths inside are relative to the file."""
    from ..limits import check_json_size

    path = Path(path)
    if not path.exists() and not path.is_symlink():
        raise InputError("project file not found", source=str(path))
    data = read_input_bytes(path, source=path.name, max_bytes=_max_json_bytes(),
                            check_size=lambda n: check_json_size(n, source=path.name))
    return loads_project(data, path=path, strict_paths=strict_paths)


def _max_json_bytes() -> int:
    from ..limits import current_limits

    return current_limits().max_json_bytes


def loads_project(text: str | bytes, path: Path | None = None, base_dir: Path | None = None,
                  strict_paths: bool = False, source: str | None = None) -> Project:
    """Parse project JSON (text, or the bytes of a file or an upload: their SHA-256 becomes the
    project's ``origin``).  Strict JSON (:func:`~gcs_core.io_utils.loads_json_strict`): NaN,
    Infinity, repeated keys, too deep or too large documents are refused."""
    src = source or (Path(path).name if path else "project")
    data = loads_json_strict(text, src)
    project = parse_project(data, path=path, base_dir=base_dir, strict_paths=strict_paths)
    return replace(project, origin=input_file(Path(path).name if path else src, text, "project"),
                   origin_json_sha256=input_file("", project.to_json()).sha256)


def save_project(project: Project, path=None) -> Path:
    """Save atomically (temporary file + rename) in the canonical JSON format."""
    path = Path(path) if path is not None else project.path
    if path is None:
        raise InputError("no file name to save the project to")
    validate_project_data(project.data, source=path.name)
    return atomic_write_text(path, project.to_json())
