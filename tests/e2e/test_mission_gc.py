"""The mission loop's garbage-collector settings are its own: set on entry, restored
on exit, also when the loop raises."""

import gc

import pytest

from sunsync.mission import _LOOP_GC_THRESHOLD, _records_gc


def test_the_loop_freezes_the_heap_and_collects_young_objects_less_often() -> None:
    before = gc.get_threshold()
    assert gc.get_freeze_count() == 0
    with _records_gc():
        assert gc.get_threshold() == (_LOOP_GC_THRESHOLD, *before[1:])
        assert gc.get_freeze_count() > 0  # what was alive before the loop is set aside
    assert gc.get_threshold() == before
    assert gc.get_freeze_count() == 0


def test_settings_are_restored_when_the_loop_raises() -> None:
    before = gc.get_threshold()
    with pytest.raises(RuntimeError), _records_gc():
        raise RuntimeError("the world failed")
    assert gc.get_threshold() == before
    assert gc.get_freeze_count() == 0


def test_a_callers_own_freeze_is_left_alone() -> None:
    gc.freeze()
    try:
        frozen = gc.get_freeze_count()
        with _records_gc():
            pass
        assert gc.get_freeze_count() == frozen
    finally:
        gc.unfreeze()
