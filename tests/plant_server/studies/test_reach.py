"""studies/reach.py: the contact-force variance per band adds up to the variance (Parseval),
and a sine's variance A^2/2 lands in its own band."""
import numpy as np
import pytest

from plant_server.studies.reach import band_variances, main


def test_band_variances_split_the_variance_by_frequency():
    t = np.arange(0.0, 20.0, 1e-3)
    f = 100.0 + 6.0 * np.sin(2 * np.pi * 1.0 * t) + 2.0 * np.sin(2 * np.pi * 10.0 * t + 0.3)
    mask = np.ones(t.size, bool)
    b = band_variances(t, f, mask, edges=(0.0, 3.0, 8.0, 12.0, 500.0), filter_hz=None)
    assert b[0] == pytest.approx(18.0, rel=1e-6) and b[2] == pytest.approx(2.0, rel=1e-6)
    assert b[1] == pytest.approx(0.0, abs=1e-9) and b[3] == pytest.approx(0.0, abs=1e-9)
    assert sum(b) == pytest.approx(np.var(f), rel=1e-9)
    # the 20 Hz analysis filter leaves both lines (|H| ~ 1 below 12 Hz, 4th-order zero-phase)
    bf = band_variances(t, f, mask, edges=(0.0, 3.0, 8.0, 12.0, 500.0))
    assert bf[0] == pytest.approx(18.0, rel=1e-3) and bf[2] == pytest.approx(2.0, rel=2e-2)


def test_a_folder_without_a_study_table_is_a_usage_error(tmp_path, capsys):
    assert main([str(tmp_path)]) == 2
    assert "table.csv" in capsys.readouterr().err
    with pytest.raises(SystemExit) as e:
        main([str(tmp_path), "--edges", "5,3"])
    assert e.value.code == 2
