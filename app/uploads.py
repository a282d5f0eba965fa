"""Uploaded files: size limits, UTF-8 decoding and in-memory zip extraction without path traversal.

Nothing here touches the disk: uploads are read from bytes and parsed by the core.  The limits are
the operator's (``gcs_core.limits``): ``max_upload_bytes`` for the uploaded file, checked before
anything is parsed, and ``max_database_bytes`` for what a zip of physical files expands to.
"""

from __future__ import annotations

import io
import zipfile
import zlib
from pathlib import PurePosixPath

from gcs_core.database.physical import PHYSICAL_FILES
from gcs_core.errors import InputError
from gcs_core.limits import check_upload_bytes, current_limits, env_var

__all__ = ["MAX_ZIP_MEMBERS", "check_upload", "decode_text", "extract_physical_zip"]

#: Most members a zip may hold.
MAX_ZIP_MEMBERS = 64


def check_upload(data: bytes, filename: str) -> None:
    """Refuse an empty upload or one larger than ``max_upload_bytes`` (before parsing it)."""
    if data is None or len(data) == 0:
        raise InputError("the uploaded file is empty", source=filename)
    check_upload_bytes(len(data), source=filename)


def decode_text(data: bytes, filename: str) -> str:
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise InputError(f"not a UTF-8 text file (byte {exc.start})", source=filename) from None


def extract_physical_zip(data: bytes, filename: str, *, max_total: int | None = None,
                         max_members: int = MAX_ZIP_MEMBERS) -> dict[str, str]:
    """``{file name: text}`` of the physical-database files in a zip (in memory).

    Members may sit at the top level or in one folder.  Rejected: absolute paths, ``..``,
    unknown file names, more than ``max_members`` members, more than ``max_total`` (default
    ``max_database_bytes``) uncompressed bytes (checked while reading, not trusted from the
    header), non UTF-8 text, a corrupt member.
    """
    check_upload(data, filename)
    limit = current_limits().max_database_bytes if max_total is None else max_total
    try:
        zf = zipfile.ZipFile(io.BytesIO(data))
    except (zipfile.BadZipFile, zipfile.LargeZipFile, OSError, ValueError, EOFError):
        raise InputError("not a valid zip file", source=filename) from None
    infos = [i for i in zf.infolist() if not i.is_dir()]
    if len(infos) > max_members:
        raise InputError(f"the zip holds {len(infos)} files; at most {max_members} are accepted", source=filename)
    out: dict[str, str] = {}
    total = 0
    for info in infos:
        name = info.filename.replace("\\", "/")
        p = PurePosixPath(name)
        if p.is_absolute() or ".." in p.parts or (p.parts and p.parts[0].endswith(":")):
            raise InputError("absolute paths and '..' are not allowed in a zip", source=f"{filename}/{name}")
        if len(p.parts) > 2:
            raise InputError("files must be at the top level of the zip or in one folder",
                             source=f"{filename}/{name}")
        base = p.name
        if base.startswith(".") or p.parts[0] == "__MACOSX":
            continue
        if base not in PHYSICAL_FILES:
            raise InputError(f"unexpected file '{base}'; a physical database holds "
                             + ", ".join(PHYSICAL_FILES), source=filename)
        if base in out:
            raise InputError(f"'{base}' appears twice in the zip", source=filename)
        try:
            with zf.open(info) as fh:
                raw = fh.read(limit - total + 1)
        except (zipfile.BadZipFile, zipfile.LargeZipFile, NotImplementedError, RuntimeError, EOFError,
                zlib.error) as exc:
            raise InputError(f"cannot read '{base}' from the zip: {exc}", source=filename) from None
        total += len(raw)
        if total > limit:
            raise InputError(f"the zip expands to more than {limit / 2**20:.3g} MiB; the limit is "
                             f"{limit / 2**20:.3g} MiB ({env_var('max_database_bytes')})", source=filename)
        out[base] = decode_text(raw, f"{filename}/{base}")
    if not out:
        raise InputError("the zip holds no physical-database file", source=filename)
    return out
