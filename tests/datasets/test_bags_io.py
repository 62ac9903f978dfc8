"""BagWriter behaviour (atomic, refuses to overwrite, one type per topic) and
the errors read_records / bag_info give for things that are not bags."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from sunsync.datasets import records as r
from sunsync.datasets.bags import PROFILES, BagWriter, Storage, bag_info, read_records
from sunsync.datasets.errors import BagFormatError

FIX = r.GnssFix(1_000, "gnss", 75.43, -89.82, 12.0, (0.01, 0, 0, 0, 0.01, 0, 0, 0, 0.04))


@pytest.mark.parametrize("storage", list(Storage), ids=[s.value for s in Storage])
def test_bag_appears_only_on_close(tmp_path: Path, storage: Storage) -> None:
    path = tmp_path / "bag"
    with BagWriter(path, storage) as bag:
        assert bag.write("/gnss/fix", FIX)
        assert not path.exists()
        assert bag.temporary_path.exists()
        assert bag.temporary_path.parent.name.startswith(".bag.writing-")
    assert (path / "metadata.yaml").is_file()
    assert [p.name for p in tmp_path.iterdir()] == ["bag"]  # no temporary left
    assert [rec for _, _, rec in read_records(path)] == [FIX]


def test_exception_inside_with_keeps_what_was_written(tmp_path: Path) -> None:
    path = tmp_path / "crashed"
    with pytest.raises(RuntimeError, match="planner died"), BagWriter(path) as bag:
        bag.write("/gnss/fix", FIX)
        bag.write("/link", r.LinkState(2_000, False))
        raise RuntimeError("planner died")
    got = [(t, rec) for t, _, rec in read_records(path)]
    assert got == [("/gnss/fix", FIX), ("/link", r.LinkState(2_000, False))]
    assert [p.name for p in tmp_path.iterdir()] == ["crashed"]


def test_refuses_to_overwrite(tmp_path: Path) -> None:
    path = tmp_path / "bag"
    with BagWriter(path) as bag:
        bag.write("/gnss/fix", FIX)
    with pytest.raises(BagFormatError, match=re.escape(str(path))) as info:
        BagWriter(path)
    assert "exists" in str(info.value)
    (tmp_path / "file.txt").write_text("not a bag")
    with pytest.raises(BagFormatError, match=r"file\.txt"):
        BagWriter(tmp_path / "file.txt")


def test_one_topic_one_type(tmp_path: Path) -> None:
    with BagWriter(tmp_path / "bag") as bag:
        with pytest.raises(BagFormatError, match="/tilt") as info:
            bag.write("/tilt", FIX)
        assert "Tilt" in str(info.value) and "GnssFix" in str(info.value)
        with pytest.raises(BagFormatError, match="/not/in/contract"):
            bag.write("/not/in/contract", FIX)
        with pytest.raises(BagFormatError, match="t_ns"):
            bag.write("/tf", r.TfMessage(()))  # no transform, so no stamp
        assert bag.write("/tf", r.TfMessage(()), t_ns=5)
    got = list(read_records(tmp_path / "bag"))
    assert got == [("/tf", 5, r.TfMessage(()))]


def test_write_returns_false_when_profile_drops(tmp_path: Path) -> None:
    image = r.CompressedImage(1_000, "stereo_right_optical", "jpeg", b"\xff\xd8\xff")
    with BagWriter(tmp_path / "bag", profile=PROFILES["mission"]) as bag:
        assert not bag.write("/stereo/right/image_raw/compressed", image)
        assert bag.write("/gnss/fix", FIX)
    assert [t for t, _, _ in read_records(tmp_path / "bag")] == ["/gnss/fix"]


def test_write_outside_with_raises(tmp_path: Path) -> None:
    bag = BagWriter(tmp_path / "bag")
    with pytest.raises(BagFormatError, match="not open"):
        bag.write("/gnss/fix", FIX)


def _not_bags(tmp_path: Path) -> list[Path]:
    text = tmp_path / "notes.txt"
    text.write_text("hello\n")
    fake_mcap = tmp_path / "fake.mcap"
    fake_mcap.write_text("not an mcap file\n")
    fake_db3 = tmp_path / "fake.db3"
    fake_db3.write_text("not sqlite\n")
    fake_bag = tmp_path / "fake.bag"
    fake_bag.write_text("#ROSBAG V2.0 but nothing else\n")
    folder = tmp_path / "folder"
    folder.mkdir()
    broken = tmp_path / "broken"
    broken.mkdir()
    (broken / "metadata.yaml").write_text("rosbag2_bagfile_information: [\n")
    return [tmp_path / "missing", text, fake_mcap, fake_db3, fake_bag, folder, broken]


def test_not_a_bag_raises_bag_format_error_naming_the_path(tmp_path: Path) -> None:
    for path in _not_bags(tmp_path):
        with pytest.raises(BagFormatError) as info:
            read_records(path)  # raises at the call, before iteration
        assert str(path) in str(info.value), path
        assert "ROS 2 bag folder" in str(info.value) or "ROS 1" in str(info.value), path
        with pytest.raises(BagFormatError, match=re.escape(str(path))):
            bag_info(path)


def test_values_the_message_cannot_hold_raise(tmp_path: Path) -> None:
    with BagWriter(tmp_path / "bag") as bag:
        status = r.ExecutiveStatus(1, 2**40, 0.0, 0.0, 0)  # goal_index is int32
        with pytest.raises(BagFormatError, match="ExecutiveStatus"):
            bag.write("/executive/status", status)
        bad_cov = r.GnssFix(1, "gnss", 1.0, 2.0, 3.0, (1.0,) * 4)
        with pytest.raises(BagFormatError, match="position_covariance_m2"):
            bag.write("/gnss/fix", bad_cov)
