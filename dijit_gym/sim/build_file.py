"""A build kept as a file (`dijit identify` writes one): versioned, checksummed, bound to the twin version.

The file holds every `BuildParams` field (format version 2 where the build carries the unit's
own servo landing tables, version 1 otherwise), the build id it had when written (checked on loading:
the same parameters give the same id, so calibrations made on the build stay its own), the twin
version it was identified on (`dijit_gym.sim.TWIN_VERSION`; another twin moves the same parameters
differently, so such a file is refused) and, optionally, the identification report. Written
atomically; a damaged or foreign file is a one-line `BuildFileError`.
"""

from __future__ import annotations

import dataclasses
import json
import os
from pathlib import Path

from dijit_gym.atomic import atomic_write_text
from dijit_gym.checked_json import checksum, read_checked_json
from dijit_gym.sim.build import BuildParams, EyeBuild
from dijit_gym.sim.linkage import EyeLinkage, FourBar, NeckLinkage

FORMAT_NAME = "dijit-gym/build"
FORMAT_VERSION = 1  # what is written for a build without landing tables
TABLES_VERSION = 2  # a build with the unit's own servo landing tables (a reader of 1 cannot hold them)
READABLE_VERSIONS = (1, 2)
SUFFIX = ".json"


class BuildFileError(ValueError):
    """A build file that cannot be used: missing, damaged, of another format or twin version."""


def build_to_dict(build: BuildParams) -> dict:
    """Every field of `build` as plain JSON values (`landing_tables` only where it has some)."""
    d = json.loads(json.dumps(dataclasses.asdict(build)))
    if not build.landing_tables:
        del d["landing_tables"]
    return d


def build_from_dict(d: dict) -> BuildParams:
    def eye(e: dict) -> EyeBuild:
        link = dict(e["linkage"])
        linkage = EyeLinkage(
            pan=FourBar(**link.pop("pan")),
            tilt=FourBar(**link.pop("tilt")),
            **{k: tuple(v) if isinstance(v, list) else v for k, v in link.items()},
        )
        rest = {k: tuple(v) for k, v in e.items() if k != "linkage"}
        return EyeBuild(linkage=linkage, **rest)

    fields = {k: tuple(v) for k, v in d.items() if k not in ("name", "eyes", "neck")}
    neck = {k: tuple(v) if isinstance(v, list) else v for k, v in d["neck"].items()}
    return BuildParams(
        name=str(d["name"]),
        eyes={cam: eye(e) for cam, e in d["eyes"].items()},
        neck=NeckLinkage(**neck),
        **fields,
    )


def save_build(build: BuildParams, path: str | os.PathLike, *, identification: dict | None = None) -> Path:
    """Write `build` (and the report that identified it) to `path`, atomically."""
    from dijit_gym.sim import TWIN_VERSION

    payload = {
        "build_id": build.build_id,
        "twin_version": TWIN_VERSION,
        "build": build_to_dict(build),
        "identification": identification,
    }
    version = TABLES_VERSION if build.landing_tables else FORMAT_VERSION
    doc = {"format": FORMAT_NAME, "format_version": version, "sha256": checksum(payload), "payload": payload}
    return atomic_write_text(path, json.dumps(doc, indent=1, allow_nan=False))


def read_build_file(path: str | os.PathLike) -> dict:
    """The checked payload of a build file: build_id, twin_version, build, identification."""
    return _read_checked(path)[1]


def _read_checked(path: str | os.PathLike) -> tuple[dict, dict]:
    from dijit_gym.sim import TWIN_VERSION

    doc, payload = read_checked_json(
        path,
        what="build file",
        format_name=FORMAT_NAME,
        versions=READABLE_VERSIONS,
        payload_key="payload",
        error=BuildFileError,
        missing="`dijit identify` writes one",
        fix="identify the unit again (`dijit identify`)",
    )
    if payload.get("twin_version") != TWIN_VERSION:
        raise BuildFileError(
            f"build file {path} was identified on twin version {payload.get('twin_version')!r}, this is twin "
            f"version {TWIN_VERSION}; identify it again (`dijit identify`) from a calibration on this twin"
        )
    return doc, payload


def load_build(path: str | os.PathLike) -> BuildParams:
    """The BuildParams a build file holds (checked: format, checksum, twin version, build id)."""
    payload = read_build_file(path)
    try:
        build = build_from_dict(payload["build"])
    except (KeyError, TypeError, ValueError) as exc:
        raise BuildFileError(f"build file {path} is damaged ({exc})") from None
    if build.build_id != payload.get("build_id"):
        raise BuildFileError(
            f"build file {path} gives build id {build.build_id}, not the {payload.get('build_id')!r} it was "
            "written with (written by another dijit-gym version?)"
        )
    return build


def build_file_record(path: str | os.PathLike) -> dict:
    """What a run made on a build file records of it (checked as `load_build` checks it): its
    build id, checksum and twin version."""
    build = load_build(path)
    doc, payload = _read_checked(path)
    return {"build_id": build.build_id, "sha256": doc["sha256"], "twin_version": payload["twin_version"]}


def is_build_file(build) -> bool:
    """Whether `build` (as `make_build` takes it) names a build file: a path ending in .json."""
    return isinstance(build, (str, os.PathLike)) and str(build).lower().endswith(SUFFIX)
