"""The parameter table as a library (rlpilot.autopilot.params): saves that cannot end the
process or follow a link, coalesced saves, files that are refused before they are read,
and cross-parameter rules checked before anything is stored."""

from __future__ import annotations

import os
import shutil
import threading

import pytest

from rlpilot.autopilot.params import Below, Params, ParamSpec

SPECS = [ParamSpec("PTCH_LIM_MAX_DEG", 8.0, 0.5, 8.0, "deg", "envelope"),
         ParamSpec("THR_MIN", 0.0, 0.0, 100.0, "%", "throttle floor"),
         ParamSpec("THR_MAX", 100.0, 0.0, 100.0, "%", "throttle ceiling")]
RULES = (Below("THR_MIN", "THR_MAX"),)


def table(path=None) -> tuple[Params, list]:
    p = Params(SPECS, path, rules=RULES)
    said: list[tuple[str, str]] = []
    p.report = lambda text, severity: said.append((text, severity))
    return p, said


def values_of(path) -> dict[str, float]:
    parts = path.read_text().split()
    return {k: float(v) for k, v in zip(parts[::2], parts[1::2])}


# ------------------------------------------------------------------ saving (findings 3, 11)
def test_a_failed_save_is_reported_and_the_new_value_stays_in_force(tmp_path):
    folder = tmp_path / "gone"
    folder.mkdir()
    p, said = table(folder / "ap.parm")
    assert p.set("PTCH_LIM_MAX_DEG", 3.0) is None and values_of(folder / "ap.parm")["PTCH_LIM_MAX_DEG"] == 3.0
    shutil.rmtree(folder)  # the directory removed under a flying autopilot
    assert p.set("PTCH_LIM_MAX_DEG", 4.0) is None  # no exception: the set is done
    assert p["PTCH_LIM_MAX_DEG"] == 4.0
    assert said == [("params: save failed (ENOENT), values in force", "warning")]
    assert len(said[0][0]) <= 50 and p.save_errors == 1  # fits one STATUSTEXT
    folder.mkdir()  # the next set tries again, and says it worked
    assert p.set("PTCH_LIM_MAX_DEG", 5.0) is None
    assert said[-1] == ("params: saved to file again", "notice")
    assert values_of(folder / "ap.parm")["PTCH_LIM_MAX_DEG"] == 5.0


def test_a_directory_at_file_tmp_does_not_stop_the_save(tmp_path):
    f = tmp_path / "ap.parm"
    (tmp_path / "ap.parm.tmp").mkdir()
    p, said = table(f)
    assert p.set("THR_MAX", 70.0) is None
    assert not said and values_of(f)["THR_MAX"] == 70.0


def test_a_symlink_at_file_tmp_is_not_followed(tmp_path):
    victim = tmp_path / "victim.txt"
    victim.write_text("precious\n")
    f = tmp_path / "ap.parm"
    os.symlink(victim, tmp_path / "ap.parm.tmp")
    p, said = table(f)
    assert p.set("THR_MAX", 60.0) is None
    assert victim.read_text() == "precious\n"  # the link's target untouched
    assert not f.is_symlink() and f.is_file() and values_of(f)["THR_MAX"] == 60.0
    assert not said
    assert sorted(x.name for x in tmp_path.iterdir()) == ["ap.parm", "ap.parm.tmp", "victim.txt"]  # no temp left


def test_a_saved_file_keeps_its_permissions(tmp_path):
    f = tmp_path / "ap.parm"
    f.write_text("")
    f.chmod(0o600)
    p, _ = table(f)
    p.set("THR_MAX", 55.0)
    assert f.stat().st_mode & 0o777 == 0o600


# ------------------------------------------------------------------ coalescing (finding 8)
def test_a_param_set_flood_is_saved_once_a_period_off_the_callers_thread(tmp_path):
    f = tmp_path / "ap.parm"
    p, said = table(f)
    p.start_writer(period_s=3600.0)  # one save now, the next one only at the flush
    try:
        writers = set()
        real = p._write
        p._write = lambda text: (writers.add(threading.current_thread().name), real(text))[1]
        for k in range(700):
            assert p.set("THR_MAX", 1.0 + (k % 99)) is None
        assert p["THR_MAX"] == 1.0 + (699 % 99)  # in force at once, whatever is on file
        assert p.flush()
        assert 1 <= p.saves <= 2, p.saves  # not 700
        assert values_of(f)["THR_MAX"] == 1.0 + (699 % 99)  # the flush wrote the last value
        assert writers == {"rlpilot-params"}
        assert not said
    finally:
        p.close()


def test_a_failed_save_from_the_writer_is_reported_on_the_thread_that_delivers(tmp_path):
    folder = tmp_path / "d"
    folder.mkdir()
    p, said = table(folder / "ap.parm")
    p.start_writer(period_s=0.0)
    try:
        shutil.rmtree(folder)
        p.set("THR_MIN", 10.0)
        assert p.flush()
        assert said == [("params: save failed (ENOENT), values in force", "warning")]
        assert p["THR_MIN"] == 10.0
    finally:
        p.close()


# ------------------------------------------------------------------ rules (finding 4)
@pytest.mark.parametrize("name, value, why", [
    ("THR_MAX", 0.0, "expected THR_MIN < THR_MAX, got 30 >= 0"),
    ("THR_MAX", 30.0, "expected THR_MIN < THR_MAX, got 30 >= 30"),
    ("THR_MIN", 50.0, "expected THR_MIN < THR_MAX, got 50 >= 50"),
    ("THR_MAX", 101.0, "THR_MAX: expected 0..100 %, got 101"),
])
def test_a_set_that_breaks_a_rule_is_neither_stored_nor_saved(tmp_path, name, value, why):
    f = tmp_path / "ap.parm"
    p, _ = table(f)
    assert p.set("THR_MIN", 30.0) is None and p.set("THR_MAX", 50.0) is None
    before = f.read_text()
    seen = []
    p.listeners.append(lambda n, v: seen.append(n))
    assert p.set(name, value) == why
    assert (p["THR_MIN"], p["THR_MAX"]) == (30.0, 50.0)  # not stored: the values in force stay
    assert f.read_text() == before and seen == []         # not saved, no listener told


def test_thr_min_above_thr_max_is_refused_and_the_old_values_stay(tmp_path):
    p, _ = table(tmp_path / "ap.parm")
    assert p.set("THR_MAX", 50.0) is None
    assert p.set("THR_MIN", 60.0) == "expected THR_MIN < THR_MAX, got 60 >= 50"
    assert (p["THR_MIN"], p["THR_MAX"]) == (0.0, 50.0)
    assert values_of(tmp_path / "ap.parm")["THR_MIN"] == 0.0


def test_a_file_is_checked_against_the_rules_as_a_whole(tmp_path):
    f = tmp_path / "ap.parm"
    p, _ = table()
    p.set("THR_MAX", 50.0)
    f.write_text("THR_MIN 60\nTHR_MAX 90\n")  # valid together, though THR_MIN 60 alone is not below 50
    assert p.load(f) == 2 and (p["THR_MIN"], p["THR_MAX"]) == (60.0, 90.0)
    f.write_text("THR_MAX 20\nPTCH_LIM_MAX_DEG 2\n")
    with pytest.raises(ValueError, match=r"expected THR_MIN < THR_MAX, got 60 >= 20"):
        p.load(f)
    assert (p["THR_MAX"], p["PTCH_LIM_MAX_DEG"]) == (90.0, 8.0)  # nothing of a refused file applied


# ------------------------------------------------------------------ loading (finding 11)
@pytest.mark.timeout(10)
def test_a_fifo_a_device_a_directory_or_a_huge_file_is_refused_before_it_is_read(tmp_path):
    fifo = tmp_path / "fifo.parm"
    os.mkfifo(fifo)  # no writer: a blocking open would hang forever
    big = tmp_path / "big.parm"
    with open(big, "wb") as fh:
        fh.truncate(3 << 30)  # sparse
    for path, expected in ((fifo, "got a FIFO; not read"), ("/dev/zero", "got a device; not read"),
                           (tmp_path, "got a directory; not read"),
                           (big, "of at most 1 MiB at " + repr(str(big)) + ", got 3221225472 bytes; not read"),
                           (tmp_path / "none.parm", "cannot read it (No such file or directory)")):
        with pytest.raises(ValueError) as e:
            Params(SPECS).load(path)
        msg = str(e.value)
        assert expected in msg and "expected a parameter file" in msg and "\n" not in msg, msg


def test_bad_lines_show_a_bounded_piece_of_what_came(tmp_path):
    f = tmp_path / "ap.parm"
    f.write_text("THR_MAX " + "9" * 100_000 + "x\n")
    with pytest.raises(ValueError) as e:
        Params(SPECS).load(f)
    assert len(str(e.value)) < 200 and "expected a number" in str(e.value)
    f.write_bytes(b"THR_MAX \xff\n")
    with pytest.raises(ValueError, match="expected UTF-8 NAME VALUE lines, got byte 0xff at offset 8"):
        Params(SPECS).load(f)


def test_param_error_is_the_common_dialects_message():
    from pymavlink.dialects.v20 import common

    from rlpilot.link import messages as wire
    from rlpilot.link.codec import Encoder

    ref = common.MAVLink(None)
    ref.robust_parsing = True
    (m,) = ref.parse_buffer(Encoder(1, 1).param_error("THR_MAX", 9, wire.MAV_PARAM_ERROR_VALUE_OUT_OF_RANGE, 255, 190))
    assert m.get_type() == "PARAM_ERROR" and m.get_msgId() == wire.MSG_PARAM_ERROR == 345
    assert (m.param_id, m.param_index, m.error, m.target_system, m.target_component) == \
        ("THR_MAX", 9, common.MAV_PARAM_ERROR_VALUE_OUT_OF_RANGE, 255, 190)
    assert wire.MAV_PARAM_ERROR_DOES_NOT_EXIST == common.MAV_PARAM_ERROR_DOES_NOT_EXIST


def test_a_value_beyond_float32_is_refused_in_one_line_not_a_traceback(tmp_path):
    from rlpilot.autopilot.params import Params, ParamSpec

    prm = Params([ParamSpec("THR_MAX", 100.0, 0.0, 100.0, "%", "throttle ceiling")])
    assert "expected 0..100" in prm.check_value("THR_MAX", 1e39)
    f = tmp_path / "p.parm"
    f.write_text("THR_MAX 1e39\n")
    with pytest.raises(ValueError, match="THR_MAX"):
        prm.load(f)
