"""What `sunsync bags process` keeps per bag, and how a re-run knows a bag is done.

A bag's folder `DIR/<name>/` holds `trajectory.tum`, `odometry/` (a ROS 2 MCAP
bag with the fused pose as nav_msgs/Odometry on /localization/odometry),
`summary.json`, and last `manifest.json`. The manifest records the input's
fingerprint (each bag file's size and modification time), the topic map's
content hash and the code version, with the size and SHA-256 of every output:
a bag is skipped on a re-run only when all of these still match, so a changed
bag, map or program, or an output that was deleted or edited, is processed
again. The manifest is written after everything else and removed before a bag
is processed, so an interrupted run never looks complete.
"""

from __future__ import annotations

import hashlib
import json
import shutil
import uuid
from collections.abc import Mapping, Sequence
from importlib import resources
from pathlib import Path
from typing import Any, Final

from sunsync import __version__
from sunsync.datasets.bags.io import BagWriter, bag_paths
from sunsync.datasets.bags.profiles import PROFILES
from sunsync.datasets.records import Odometry
from sunsync.outputs import write_json_atomic

TRAJECTORY: Final = "trajectory.tum"
ODOMETRY_BAG: Final = "odometry"
SUMMARY: Final = "summary.json"
MANIFEST: Final = "manifest.json"
ODOMETRY_TOPIC: Final = "/localization/odometry"
#: Packages and modules whose source makes the code version (what a result depends on).
_CODE_PACKAGES: Final = ("sunsync.localization", "sunsync.datasets.bags")
_CODE_MODULES: Final = ("topic_map.py", "bag_sensors.py", "bag_outputs.py", "bags_process.py")


def code_version() -> str:
    """sunsync's version and a hash of the sources the results depend on."""
    digest = hashlib.sha256()
    files = [
        f
        for package in _CODE_PACKAGES
        for f in resources.files(package).iterdir()
        if f.name.endswith(".py")
    ]
    files += [resources.files("sunsync") / name for name in _CODE_MODULES]
    for f in sorted(files, key=lambda f: f.name):
        digest.update(f.name.encode())
        digest.update(f.read_bytes())
    return f"{__version__}+{digest.hexdigest()[:16]}"


def input_fingerprint(bag: Path) -> list[list[Any]]:
    """[name, size, mtime_ns] of each file of the bag (one, or a ROS 2 folder's)."""
    files: list[Path] = []
    for p in bag_paths(bag):
        files += sorted(f for f in p.iterdir() if f.is_file()) if p.is_dir() else [p]
    return [[f.name, f.stat().st_size, f.stat().st_mtime_ns] for f in files]


def manifest_key(bag: Path, topic_map_sha256: str, code: str) -> dict[str, Any]:
    """What must be unchanged for a bag's outputs to be reused (`code`: `code_version()`)."""
    return {
        "bag": str(bag),
        "files": input_fingerprint(bag),
        "topic_map_sha256": topic_map_sha256,
        "code_version": code,
    }


def _file_digest(path: Path) -> list[Any]:
    return [path.stat().st_size, hashlib.sha256(path.read_bytes()).hexdigest()]


def _output_files(folder: Path) -> list[Path]:
    bag = folder / ODOMETRY_BAG
    files = [folder / TRAJECTORY, folder / SUMMARY]
    return files + (sorted(f for f in bag.iterdir() if f.is_file()) if bag.is_dir() else [])


def write_manifest(folder: Path, key: Mapping[str, Any]) -> None:
    """Seal `folder`'s outputs: written last, after every output is in place."""
    outputs = {str(f.relative_to(folder)): _file_digest(f) for f in _output_files(folder)}
    write_json_atomic(folder / MANIFEST, {"key": dict(key), "outputs": outputs})


def completed_entry(folder: Path, key: Mapping[str, Any]) -> dict[str, Any] | None:
    """The per-bag summary of a finished run with the same key whose outputs are all
    still as written; None when the bag must be processed again."""
    try:
        manifest = json.loads((folder / MANIFEST).read_text(encoding="utf-8"))
        if manifest["key"] != json.loads(json.dumps(dict(key))):
            return None
        for name, digest in manifest["outputs"].items():
            if _file_digest(folder / name) != digest:
                return None
        entry = json.loads((folder / SUMMARY).read_text(encoding="utf-8"))
    except (OSError, ValueError, KeyError, TypeError):
        return None
    return entry if isinstance(entry, dict) and entry.get("status") == "ok" else None


def clear_outputs(folder: Path) -> None:
    """Remove a previous run's outputs, manifest first."""
    (folder / MANIFEST).unlink(missing_ok=True)
    (folder / TRAJECTORY).unlink(missing_ok=True)
    shutil.rmtree(folder / ODOMETRY_BAG, ignore_errors=True)


def write_odometry_bag(folder: Path, records: Sequence[Odometry]) -> Path:
    """The fused poses as nav_msgs/Odometry on /localization/odometry, in a ROS 2
    MCAP bag `folder/odometry`: written in a hidden folder beside it, then moved
    into place (a ROS 2 bag names its storage file after its folder, so the bag
    is written under its final name)."""
    final = folder / ODOMETRY_BAG
    aside = folder / f".{ODOMETRY_BAG}.{uuid.uuid4().hex[:12]}"
    try:
        with BagWriter(aside / ODOMETRY_BAG, profile=PROFILES["full"]) as bag:
            for r in records:
                bag.write(ODOMETRY_TOPIC, r)
        shutil.rmtree(final, ignore_errors=True)
        (aside / ODOMETRY_BAG).rename(final)
    finally:
        shutil.rmtree(aside, ignore_errors=True)
    return final
