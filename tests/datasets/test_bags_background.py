"""The background bag writer (rosbags' writer in a spawned process) writes the bag the
in-process writer writes, byte for byte, in both storages; and a writer process that
dies is a BagFormatError naming the bag, not a hang or a silent loss."""

from __future__ import annotations

from pathlib import Path

import pytest
from sunsync.datasets.bags import PROFILES, BagWriter, Storage
from sunsync.datasets.bags.io import _BATCH
from sunsync.datasets.errors import BagFormatError
from test_bags_roundtrip import CASES


def _write(path: Path, storage: Storage, background: bool, repeat: int) -> None:
    with BagWriter(path, storage, PROFILES["full"], background=background) as bag:
        for k in range(repeat):  # more than one batch: the cases again, 1 us later each time
            for topic, record in CASES.values():
                assert bag.write(topic, record, t_ns=_stamp(record) + 1000 * k), topic


def _stamp(record: object) -> int:
    transforms = getattr(record, "transforms", None)
    return int(transforms[-1].t_ns if transforms else record.t_ns)  # type: ignore[attr-defined]


@pytest.mark.parametrize("storage", list(Storage), ids=[s.value for s in Storage])
def test_background_writes_the_same_bytes(tmp_path: Path, storage: Storage) -> None:
    repeat = _BATCH // len(CASES) + 2
    _write(tmp_path / "here" / "bag", storage, False, repeat)
    _write(tmp_path / "there" / "bag", storage, True, repeat)
    here = sorted(p for p in (tmp_path / "here" / "bag").iterdir())
    there = sorted(p for p in (tmp_path / "there" / "bag").iterdir())
    assert [p.name for p in here] == [p.name for p in there]
    for a, b in zip(here, there, strict=True):
        assert a.read_bytes() == b.read_bytes(), a.name


def test_a_dead_writer_process_is_a_bag_error(tmp_path: Path) -> None:
    topic, record = next(iter(CASES.values()))
    bag = BagWriter(tmp_path / "bag", background=True)
    bag.open()
    bag.write(topic, record)
    process = bag._writer._process  # type: ignore[union-attr]
    process.kill()
    process.join()
    with pytest.raises(BagFormatError, match=r"writer process of bag .* failed"):
        for k in range(2 * _BATCH):
            bag.write(topic, record, t_ns=_stamp(record) + k)
        bag.close()
