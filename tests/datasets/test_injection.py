"""The injection timeline: parsing, typed errors that name file, entry and field, and
the record-level application of each fault kind."""

from pathlib import Path

import pytest
from sunsync.datasets.errors import InjectionError
from sunsync.datasets.injection import (
    OBSTACLE_RANGE_M,
    Fault,
    FaultKind,
    apply_faults,
    load_timeline,
    parse_timeline,
)
from sunsync.datasets.records import (
    AutonomyMode,
    BumperEvent,
    Diagnostics,
    DiagnosticStatus,
    GnssFix,
    HardwareStatus,
    LinkState,
)

EXAMPLE = """
[[delay]]
at_s = 14400.0
duration_s = 10800.0

[[fault]]
kind = "laser_obstacle"
at_s = 3600.0
duration_s = 20.0

[[fault]]
kind = "heartbeat_lost"
at_s = 100
duration_s = 5
process = "navigator"

[[operator]]
at_s = 3640.0
mode = "autonomous"
"""


def test_parses_every_section_and_sorts_the_boundaries(tmp_path: Path) -> None:
    path = tmp_path / "t.toml"
    path.write_text(EXAMPLE)
    tl = load_timeline(path)
    assert [f.kind for f in tl.faults] == [FaultKind.HEARTBEAT_LOST, FaultKind.LASER_OBSTACLE]
    assert tl.faults[0].process == "navigator"
    assert tl.delays[0].duration_s == 10800.0
    assert tl.operator[0].mode is AutonomyMode.AUTONOMOUS
    assert tl.boundaries_s() == (100.0, 105.0, 3600.0, 3620.0, 14400.0, 25200.0)
    assert tl.held_at(14400.0) and not tl.held_at(25200.0)  # [at, at + duration)
    assert [f.kind for f in tl.faults_at(3619.9)] == [FaultKind.LASER_OBSTACLE]


@pytest.mark.parametrize(
    ("doc", "words"),
    [
        ({"fault": [{"kind": "meteor", "at_s": 1, "duration_s": 1}]}, ["fault[0]", "meteor"]),
        ({"fault": [{"kind": "gps_dropout", "duration_s": 1}]}, ["fault[0]", "at_s"]),
        ({"delay": [{"at_s": 1, "duration_s": 0}]}, ["delay[0]", "duration_s", "> 0"]),
        ({"delay": [{"at_s": -5, "duration_s": 3}]}, ["delay[0]", "at_s", ">= 0"]),
        ({"delay": [{"at_s": "soon", "duration_s": 3}]}, ["delay[0]", "'soon'"]),
        ({"operator": [{"at_s": 1, "mode": "manual"}]}, ["operator[0]", "manual"]),
        ({"faults": []}, ["unknown section", "faults"]),
    ],
)
def test_bad_entries_name_file_entry_and_field(doc: dict, words: list[str]) -> None:
    with pytest.raises(InjectionError) as err:
        parse_timeline(doc, "x.toml")
    for w in ["x.toml", *words]:
        assert w in str(err.value)


def test_unreadable_files_raise_typed_errors(tmp_path: Path) -> None:
    with pytest.raises(InjectionError, match="does not exist"):
        load_timeline(tmp_path / "missing.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[[delay]\n")
    with pytest.raises(InjectionError, match="not valid TOML"):
        load_timeline(bad)


def _nominal(t: int) -> list[tuple[str, object]]:
    diag = Diagnostics(
        t,
        (
            DiagnosticStatus("stereo_mapper", 0, "ok", "h", (("stereo_valid_fraction", "0.9"),)),
            DiagnosticStatus("navigator", 0, "ok", "h", ()),
        ),
    )
    return [
        ("/bumper", BumperEvent(t, "front_axle", False, None, None)),
        ("/hardware/status", HardwareStatus(t, False, (True,) * 4, (1.0,) * 4, ())),
        ("/link", LinkState(t, True)),
        ("/gnss/fix", GnssFix(t, "gnss", 75.4, -89.8, 100.0, (0.0009,) * 9)),
        ("/diagnostics", diag),
    ]


@pytest.mark.parametrize("kind", list(FaultKind))
def test_each_fault_changes_exactly_its_records(kind: FaultKind) -> None:
    nominal = _nominal(5)
    faulty = apply_faults(nominal, (Fault(kind, 0.0, 10.0, "navigator"),))
    changed = {t for (t, a), (_, b) in zip(nominal, faulty, strict=False) if a != b}
    if kind is FaultKind.GPS_DROPOUT:
        assert [t for t, _ in faulty] == [t for t, _ in nominal if t != "/gnss/fix"]
        return
    assert len(faulty) == len(nominal)
    expect = {
        FaultKind.LASER_OBSTACLE: {"/bumper"},
        FaultKind.AXLE_LIMIT: {"/hardware/status"},
        FaultKind.AMPLIFIER_CURRENT_LIMIT: {"/hardware/status"},
        FaultKind.COMM_OUTAGE: {"/link"},
        FaultKind.HEARTBEAT_LOST: {"/diagnostics"},
        FaultKind.STEREO_BLINDED: {"/diagnostics"},
    }[kind]
    assert changed == expect
    rec = dict(faulty)
    if kind is FaultKind.LASER_OBSTACLE:
        assert rec["/bumper"].stop and rec["/bumper"].nearest_range_m == OBSTACLE_RANGE_M
    if kind is FaultKind.HEARTBEAT_LOST:
        assert [s.name for s in rec["/diagnostics"].statuses] == ["stereo_mapper"]
    assert apply_faults(nominal, ()) == nominal
