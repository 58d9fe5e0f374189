"""Versioned, checksummed JSON files: `{"format", "format_version", "sha256", <payload key>: {...}}`.

Calibration files and build files are both of this shape: one reader checks it, so that every such
file is refused the same way, in one line naming the file and what to do.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path


def checksum(payload: dict) -> str:
    """sha256 of the payload's canonical JSON (sorted keys, no whitespace, no NaN)."""
    canonical = json.dumps(payload, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(canonical.encode()).hexdigest()


def read_checked_json(
    path: str | os.PathLike,
    *,
    what: str,
    format_name: str,
    versions: tuple[int, ...],
    payload_key: str,
    error: type[Exception],
    missing: str,
    fix: str,
) -> tuple[dict, dict]:
    """(document, payload) of a file of this shape, or `error` in one line: `what` names the kind
    of file, `missing` says how one is made, `fix` what to do about a damaged or foreign one."""
    path = Path(path)
    if not path.is_file():
        raise error(f"no {what} at {path}; {missing}")
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise error(f"{what} {path} is damaged (not valid JSON: {exc}); {fix}") from None
    except OSError as exc:
        raise error(f"{what} {path} cannot be read ({exc.strerror or exc})") from None
    if not isinstance(doc, dict) or doc.get("format") != format_name:
        raise error(f"{path} is not a dijit-gym {what} (format {format_name!r})")
    if doc.get("format_version") not in versions:
        raise error(
            f"{what} {path} has format version {doc.get('format_version')!r}; this dijit-gym reads "
            f"version{'s' if len(versions) > 1 else ''} {', '.join(map(str, versions))}; {fix}"
        )
    payload = doc.get(payload_key)
    if not isinstance(payload, dict) or doc.get("sha256") != checksum(payload):
        raise error(f"{what} {path} is damaged (checksum mismatch); {fix}")
    return doc, payload
