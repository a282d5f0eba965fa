"""C99 header of the gain tables for flight software and hardware-in-the-loop rigs.

``gcs_gains.h`` holds ``static const double`` tables on their time grid, the integrator
flags as ``static const unsigned char``, the coefficient tables, the filter chain's continuous
coefficients per section, the open-loop state-space matrices per instant and two ``static
inline`` helpers:
``gcs_interp`` (linear interpolation clamped at the ends, as numpy.interp) and
``gcs_flag_at`` (the flag of the grid instant at or before t, as ``GainTable.at``).
It compiles warning-free with ``cc -Wall -Wextra -Werror -std=c99`` (tested).
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..io_utils import atomic_write_text
from .data import ExportData

__all__ = ["c_header", "write_c", "C_FILE", "c_identifier", "c_string"]

C_FILE = "gcs_gains.h"
_PER_LINE = 4


def c_identifier(name: str) -> str:
    """A C identifier from a column name (``bend1_omega`` stays, anything else becomes ``_``)."""
    ident = re.sub(r"[^0-9A-Za-z_]", "_", name)
    return ident if not ident[:1].isdigit() else "_" + ident


def c_string(text: str) -> str:
    """A C string literal of any text: printable ASCII kept, everything else as octal escapes
    (so no quote, backslash, trigraph, newline or non-ASCII byte reaches the source)."""
    out = []
    for b in str(text).encode("utf-8"):
        ch = chr(b)
        if 32 <= b < 127 and ch not in '"\\?':
            out.append(ch)
        else:
            out.append(f"\\{b:03o}")
    return '"' + "".join(out) + '"'


def _comment(text: str) -> str:
    """Text safe inside a ``/* */`` comment: printable ASCII, no ``*/``."""
    s = "".join(c if 32 <= ord(c) < 127 else "?" for c in str(text))
    return s.replace("*/", "* /").replace("/*", "/ *")


def _num(x: float, where: str) -> str:
    if not np.isfinite(x):
        raise InputError(f"cannot write the non-finite value {x!r} to a C header", key=where)
    text = repr(float(x))
    return text if any(c in text for c in ".en") else text + ".0"


def _values(arr, where: str) -> str:
    vals = [_num(v, where) for v in np.asarray(arr, float).ravel()]
    lines = [", ".join(vals[i:i + _PER_LINE]) for i in range(0, len(vals), _PER_LINE)]
    return "\n    " + ",\n    ".join(lines) + "\n"


def _array(name: str, arr, dims: str, where: str) -> str:
    return f"static const double {name}{dims} = {{{_values(arr, where)}}};\n"


def _nested(name: str, M: np.ndarray, dims: str, where: str) -> str:
    """A 3-D table [instant][row][col] written with braces per instant and row."""
    blocks = []
    for k in range(M.shape[0]):
        rows = ["{" + ", ".join(_num(v, where) for v in M[k, i]) + "}" for i in range(M.shape[1])]
        blocks.append("    { /* instant %d */\n        %s\n    }" % (k, ",\n        ".join(rows)))
    return f"static const double {name}{dims} = {{\n" + ",\n".join(blocks) + "\n};\n"


def _rows(name: str, M: np.ndarray, dims: str, where: str) -> str:
    """A 2-D table [instant][column], one brace per instant."""
    rows = ["{" + ", ".join(_num(v, where) for v in row) + "}" for row in M]
    lines = [", ".join(rows[i:i + 2]) for i in range(0, len(rows), 2)]
    return f"static const double {name}{dims} = {{\n    " + ",\n    ".join(lines) + "\n};\n"


def _names(name: str, names, dim: str) -> str:
    return f"static const char *const {name}[{dim}] = {{" + ", ".join(c_string(s) for s in names) + "};\n"


def _flags(name: str, arr, dim: str) -> str:
    vals = [str(int(v)) for v in np.asarray(arr).ravel()]
    lines = [", ".join(vals[i:i + 20]) for i in range(0, len(vals), 20)]
    return f"static const unsigned char {name}[{dim}] = {{\n    " + ",\n    ".join(lines) + "\n};\n"


_HELPERS = """
/* Linear interpolation of table y on the strictly increasing grid t (n points), clamped at
 * the ends (the same as numpy.interp).  Example: gcs_interp(gcs_t_s, gcs_KP, GCS_N, 57.3). */
static inline double gcs_interp(const double *t, const double *y, size_t n, double x)
{
    size_t lo = 0, hi;
    if (n == 0) return 0.0;
    if (n == 1 || x <= t[0]) return y[0];
    if (x >= t[n - 1]) return y[n - 1];
    hi = n - 1;
    while (hi - lo > 1) {
        size_t mid = lo + (hi - lo) / 2;
        if (t[mid] <= x) lo = mid; else hi = mid;
    }
    return y[lo] + (y[hi] - y[lo]) * (x - t[lo]) / (t[hi] - t[lo]);
}

/* The flag of the grid instant at or before x (the first one before the grid). */
static inline unsigned char gcs_flag_at(const double *t, const unsigned char *flag, size_t n, double x)
{
    size_t lo = 0, hi;
    if (n == 0) return 0;
    if (x < t[0]) return flag[0];
    if (x >= t[n - 1]) return flag[n - 1];
    hi = n - 1;
    while (hi - lo > 1) {
        size_t mid = lo + (hi - lo) / 2;
        if (t[mid] <= x) lo = mid; else hi = mid;
    }
    return flag[lo];
}
"""


def c_header(data: ExportData) -> str:
    """The text of ``gcs_gains.h``."""
    n, nx, nu, ny = data.n, data.A.shape[1], data.B.shape[2], data.C.shape[1]
    lq = data.lq
    out = [
        "/* gcs_gains.h: gain tables for flight software and hardware-in-the-loop simulation.\n",
        f" * Generated by GCS Studio {_comment(data.version)} on {_comment(data.generated)}\n",
        f" * from project: {_comment(data.project_name)}\n",
        *([f" * Gains: {_comment(data.gain_source)} (not the LQ design's Eq. 7 schedule)\n"]
          if data.gain_source != "lq" else []),
        " * Units: SI, radians.  Controller: beta_c = KP*e + KI*int(e) - KD*omega_m, e = theta_ref - theta_m.\n",
        " * Do not edit: regenerate with `gcs export PROJECT --format c`. */\n",
        "#ifndef GCS_GAINS_H\n#define GCS_GAINS_H\n\n#include <stddef.h>\n\n",
        f"static const char gcs_project_name[] = {c_string(data.project_name)};\n",
        f"static const char gcs_version[] = {c_string(data.version)};\n\n",
        "/* LQ design */\n",
        f"#define GCS_T_DESIGN_S {_num(lq['t_design_s'], 'lq.t_design_s')}\n",
        f"#define GCS_ZETA {_num(lq['zeta'], 'lq.zeta')}\n",
        f"#define GCS_OMEGA_D_RAD_S {_num(lq['omega_d'], 'lq.omega_d')}\n",
        f"#define GCS_P0_PER_S {_num(lq['p0'], 'lq.p0')}\n\n",
        "/* Schedule grid and gain tables (KP [rad/rad], KI [1/s], KD [s]) */\n",
        f"#define GCS_N {n}\n",
        _array("gcs_t_s", data.gains["t_s"], "[GCS_N]", "gains.t_s"),
    ]
    for c in ("KP", "KI", "KD", "KP_uncapped", "KD_uncapped"):
        out.append(_array(f"gcs_{c}", data.gains[c], "[GCS_N]", f"gains.{c}"))
    out.append("/* 1 where the integrator is on, 0 inside an integrator-off window */\n")
    out.append(_flags("gcs_integrator_on", data.gains["integrator_on"], "GCS_N"))
    out.append("/* 1 where a sensor-fault-tolerance cap lowered KP or KD */\n")
    out.append(_flags("gcs_capped", data.gains["capped"], "GCS_N"))
    out.append("\n/* Coefficient tables on the schedule grid gcs_t_s */\n")
    for k, v in data.coefficients.items():
        if k != "t_s":
            out.append(_array(f"gcs_coef_{c_identifier(k)}", v, "[GCS_N]", f"coefficients.{k}"))
    out.append("\n/* Database at full resolution, on its own grid gcs_db_t_s */\n")
    out.append(f"#define GCS_DB_N {data.database['t_s'].size}\n")
    for k, v in data.database.items():
        name = "gcs_db_t_s" if k == "t_s" else f"gcs_db_{c_identifier(k)}"
        out.append(_array(name, v, "[GCS_DB_N]", f"database.{k}"))
    out.append("\n/* Filter chain after the PI + rate law, sections in order, on gcs_t_s: section k is\n"
               " * H(s) = (num[0] s^2 + num[1] s + num[2]) / (den[0] s^2 + den[1] s + den[2]) */\n")
    out.append(f"#define GCS_N_FILTERS {len(data.filter_sections)}\n")
    if data.filters is not None:
        out.append(_names("gcs_filter_names", [x[0] for x in data.filter_sections], "GCS_N_FILTERS"))
        out.append(_names("gcs_filter_types", [x[1] for x in data.filter_sections], "GCS_N_FILTERS"))
        for name, _typ, _order in data.filter_sections:
            ident = c_identifier(name)
            for part, cols in (("num", ("b2", "b1", "b0")), ("den", ("a2", "a1", "a0"))):
                M = np.stack([data.filters[f"{name}_{c}"] for c in cols], axis=1)
                out.append(_rows(f"gcs_filter_{ident}_{part}", M, "[GCS_N][3]", f"filters.{name}.{part}"))
    out.append("\n/* Open loop u -> y per instant of gcs_t_s (close with u = -y): x' = A x + B u, y = C x + D u */\n")
    out.append(f"#define GCS_NX {nx}\n#define GCS_NU {nu}\n#define GCS_NY {ny}\n")
    out.append(_names("gcs_ss_states", data.states, "GCS_NX"))
    out.append(_names("gcs_ss_inputs", data.inputs, "GCS_NU"))
    out.append(_names("gcs_ss_outputs", data.outputs, "GCS_NY"))
    out.append(_nested("gcs_ss_A", data.A, "[GCS_N][GCS_NX][GCS_NX]", "statespace.A"))
    out.append(_nested("gcs_ss_B", data.B, "[GCS_N][GCS_NX][GCS_NU]", "statespace.B"))
    out.append(_nested("gcs_ss_C", data.C, "[GCS_N][GCS_NY][GCS_NX]", "statespace.C"))
    out.append(_nested("gcs_ss_D", data.D, "[GCS_N][GCS_NY][GCS_NU]", "statespace.D"))
    out.append(_HELPERS)
    out.append("\n#endif /* GCS_GAINS_H */\n")
    return "".join(out)


def write_c(data: ExportData, out: Path, real: str = "double") -> list[Path]:
    """``gcs_gains.h``, and with a sampled controller the reference ``gcs_step()``
    (:mod:`.cstep`, arithmetic in ``real``: "double" or "float")."""
    from .cstep import controller_c_files

    files = {C_FILE: c_header(data), **controller_c_files(data, real)}  # every text first: no partial set
    return [atomic_write_text(Path(out) / name, text) for name, text in files.items()]
