"""plant_server.results.trace: exact round trip, truncated files, clear errors."""
from __future__ import annotations

import math

import numpy as np
import pytest

from plant_server.results.trace import read_trace, split_header_field

HEADER = ["k", "t [s]", "x [m]", "contact_force [N]", "z_head [m]", "u_force [N]"]


def _rows(n, seed=0):
    rng = np.random.default_rng(seed)
    data = rng.standard_normal((n, len(HEADER) - 2)) * [1e3, 100, 1e-3, 10]
    return [[k, k * 0.001, *map(float, row)] for k, row in enumerate(data)]


def _write(path, rows, header=HEADER, tail=""):
    lines = [",".join(header)] + [",".join(repr(v) for v in r) for r in rows]
    path.write_text("\n".join(lines) + "\n" + tail)
    return path


def test_round_trip_is_exact(tmp_path):
    rows = _rows(500)
    tr = read_trace(_write(tmp_path / "trace.csv", rows))
    assert tr.n_rows == 500 and len(tr) == 500
    assert tr.names == ("k", "t", "x", "contact_force", "z_head", "u_force")
    assert tr.units == {"k": "", "t": "s", "x": "m", "contact_force": "N", "z_head": "m",
                        "u_force": "N"}
    assert tr.last_complete_step == 499
    assert not tr.truncated
    arr = np.array(rows, dtype=float)
    for j, name in enumerate(tr.names):
        assert tr[name].dtype == np.float64
        assert np.array_equal(tr[name], arr[:, j])  # bit-exact (repr round trip)
    assert tr.k.dtype == np.int64
    assert tr.measurements == ["x", "contact_force", "z_head"]
    assert tr.controls == ["u_force"]
    assert tr.complete_nbytes == (tmp_path / "trace.csv").stat().st_size


def test_truncated_last_line_is_ignored(tmp_path):
    rows = _rows(100)
    p = _write(tmp_path / "trace.csv", rows, tail="100,0.1,12.3456,98.7")
    tr = read_trace(p)
    assert tr.n_rows == 100
    assert tr.last_complete_step == 99
    assert tr.truncated
    data = p.read_bytes()
    assert data[:tr.complete_nbytes].endswith(b"\n")
    assert data[tr.complete_nbytes:] == b"100,0.1,12.3456,98.7"


def test_truncated_mid_number_and_nul_tail(tmp_path):
    rows = _rows(20)
    p = _write(tmp_path / "trace.csv", rows)
    p.write_bytes(p.read_bytes() + b"20,0.02,1.5" + b"\x00" * 64)
    tr = read_trace(p)
    assert tr.n_rows == 20 and tr.truncated and tr.last_complete_step == 19
    p.write_bytes(_write(tmp_path / "b.csv", rows).read_bytes() + b"\x00" * 10)
    tr = read_trace(p)
    assert tr.n_rows == 20 and tr.truncated


def test_header_only_and_empty(tmp_path):
    p = _write(tmp_path / "trace.csv", [])
    tr = read_trace(p)
    assert tr.n_rows == 0 and tr.last_complete_step is None
    assert tr["contact_force"].shape == (0,)
    (tmp_path / "e.csv").write_text("")
    with pytest.raises(ValueError, match="empty"):
        read_trace(tmp_path / "e.csv")
    (tmp_path / "h.csv").write_text("k,t [s],x [")
    with pytest.raises(ValueError, match="header line is incomplete"):
        read_trace(tmp_path / "h.csv")


def test_malformed_value_names_file_and_line(tmp_path):
    rows = _rows(10)
    p = _write(tmp_path / "trace.csv", rows)
    text = p.read_text().split("\n")
    text[4] = text[4].replace(text[4].split(",")[3], "abc", 1)  # line 5 of the file
    p.write_text("\n".join(text))
    with pytest.raises(ValueError) as ei:
        read_trace(p)
    msg = str(ei.value)
    assert f"{p}:5" in msg and "contact_force" in msg and "'abc'" in msg


@pytest.mark.parametrize("columns", [None, ["x"]])
def test_wrong_field_count_names_line(tmp_path, columns):
    rows = _rows(10)
    p = _write(tmp_path / "trace.csv", rows)
    text = p.read_text().split("\n")
    text[7] = text[7] + ",1.0"  # line 8 has one value too many
    p.write_text("\n".join(text))
    with pytest.raises(ValueError, match=rf"{p}:8: expected 6 comma-separated values.*found 7"):
        read_trace(p, columns=columns)


def test_duplicate_column_rejected(tmp_path):
    p = _write(tmp_path / "trace.csv", [], header=["k", "t [s]", "x [m]", "x [mm]"])
    with pytest.raises(ValueError, match="twice"):
        read_trace(p)


def test_column_subset_and_special_values(tmp_path):
    rows = _rows(5)
    rows[2][3] = math.nan
    rows[3][4] = math.inf
    p = _write(tmp_path / "trace.csv", rows)
    tr = read_trace(p, columns=["contact_force", "z_head", "missing"])
    assert tr.names == ("k", "t", "contact_force", "z_head")
    assert "x" not in tr and "missing" not in tr
    assert math.isnan(tr["contact_force"][2]) and tr["z_head"][3] == math.inf
    with pytest.raises(KeyError, match="no column 'x'"):
        tr["x"]


def test_crlf_and_header_without_units():
    assert split_header_field("contact_force [N]") == ("contact_force", "N")
    assert split_header_field(" in_contact [1] ") == ("in_contact", "1")
    assert split_header_field("k") == ("k", "")


def test_crlf_file(tmp_path):
    p = tmp_path / "trace.csv"
    p.write_bytes(b"k,t [s],x [m]\r\n0,0.0,1.5\r\n1,0.001,1.75\r\n")
    tr = read_trace(p)
    assert tr.n_rows == 2 and tr["x"].tolist() == [1.5, 1.75] and tr.units["x"] == "m"


def test_a_long_trace_reads_back_exactly(tmp_path):
    """50 000 rows of 17-digit floats, every bit back (its speed: python bench/trace_read.py)."""
    n = 50_000
    k = np.arange(n)
    data = np.column_stack([k, k * 1e-3, np.random.default_rng(1).standard_normal((n, 8))])
    header = ["k", "t [s]"] + [f"c{i} [N]" for i in range(8)]
    p = tmp_path / "trace.csv"
    np.savetxt(p, data, delimiter=",", header=",".join(header), comments="", fmt="%.17g")
    tr = read_trace(p)
    assert tr.n_rows == n and np.array_equal(tr["c3"], data[:, 5])


def test_the_controller_column_reads_as_names(tmp_path):
    p = tmp_path / "trace.csv"
    p.write_text("k,t [s],x [m],u_force [N],controller\n0,0.0,1.5,0.0,passive\n1,0.001,1.6,2.0,pd\n")
    tr = read_trace(p)
    assert list(tr["controller"]) == ["passive", "pd"] and list(tr["x"]) == [1.5, 1.6]
    assert "controller" not in read_trace(p, columns=["x"]).names
