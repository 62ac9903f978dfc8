"""Moving AI Lab grid benchmarks (Sturtevant, "Benchmarks for Grid-Based
Pathfinding", IEEE TCIAIG 2012): `.map` files and their `.scen` scenario lists,
used to check D* against published optimal lengths.

Map format: a header (``type octile``, ``height H``, ``width W``, ``map``), then H
rows of W characters; ``.``, ``G`` and ``S`` are passable, everything else is not.
Scenario format: a ``version`` line, then rows of bucket, map name, map width,
map height, start x, start y, goal x, goal y, optimal length; x is the column
and y the row. Lengths are for 8-connected moves, diagonals sqrt 2, no corner
cutting.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray
from sunsync.datasets.errors import SunsyncError

PASSABLE = ".GS"


class MovingAiFormatError(SunsyncError):
    """A Moving AI `.map` or `.scen` file that does not parse."""


@dataclass(frozen=True)
class Scenario:
    """One `.scen` row: cells as (row, col), and the optimal length in cells."""

    index: int  # row number in the file, from 0 (after the version line)
    bucket: int
    start: tuple[int, int]
    goal: tuple[int, int]
    optimal_length: float


def read_map(path: Path) -> NDArray[np.bool_]:
    """Passability grid (rows, cols) of a `.map` file: True where passable."""
    lines = Path(path).read_text().splitlines()
    header: dict[str, str] = {}
    for i, line in enumerate(lines):
        word, _, value = line.strip().partition(" ")
        if word == "map":
            body = lines[i + 1 :]
            break
        header[word] = value.strip()
    else:
        raise MovingAiFormatError(f"{path}: no 'map' line ends the header; is it a .map file?")
    try:
        rows, cols = int(header["height"]), int(header["width"])
    except (KeyError, ValueError):
        raise MovingAiFormatError(
            f"{path}: header needs integer 'height' and 'width' lines, got {header}"
        ) from None
    body = [b.rstrip("\r\n") for b in body[:rows]]
    if len(body) != rows or any(len(b) < cols for b in body):
        raise MovingAiFormatError(
            f"{path}: header says {rows} rows of {cols} cells but the grid has "
            f"{len(body)} rows (shortest {min((len(b) for b in body), default=0)})"
        )
    chars = np.array([list(b[:cols]) for b in body])
    return np.isin(chars, list(PASSABLE))


def read_scen(path: Path) -> list[Scenario]:
    """All rows of a `.scen` file."""
    out = []
    lines = Path(path).read_text().splitlines()
    rows = [ln for ln in lines if ln.strip() and not ln.startswith("version")]
    for k, line in enumerate(rows):
        f = line.split("\t") if "\t" in line else line.split()
        try:
            bucket = int(f[0])
            sx, sy, gx, gy = (int(v) for v in f[4:8])
            opt = float(f[8])
        except (IndexError, ValueError):
            raise MovingAiFormatError(
                f"{path}: row {k + 1} {line!r} is not 'bucket map w h sx sy gx gy optimal'"
            ) from None
        out.append(Scenario(k, bucket, (sy, sx), (gy, gx), opt))
    return out


def map_for_scen(scen_path: Path) -> Path:
    """The `.map` beside a `.scen`: ``x.scen`` -> ``x.map``, GPPC's ``x.map.scen`` -> ``x.map``."""
    p = Path(scen_path)
    name = p.name[: -len(".scen")] if p.name.endswith(".scen") else p.name
    return p.with_name(name if name.endswith(".map") else name + ".map")
