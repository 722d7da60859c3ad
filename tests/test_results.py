"""HDF5 results: dimension scales, units, provenance, xarray compatibility, symmetric write/open, bad files."""

from __future__ import annotations

import warnings

import h5py
import numpy as np
import pytest
import xarray as xr
from helpers import short_case

from wormti import open_results, simulate, write_results
from wormti.io.files import umask as _umask
from wormti.io.results import SCHEMA, ResultsError
from wormti.numerics.outputs import UnsteadyWarning


@pytest.fixture(scope="module")
def results():
    case = short_case("well.td_m=600", "tools.shaker_positions_m=[150, 300, 450]", "numerics.duration_s=1.0",
                      "numerics.settle_s=0.2")
    with warnings.catch_warnings():  # a 1 s run, not steady on purpose: it feeds the file tests (whichever runs first)
        warnings.simplefilter("ignore", UnsteadyWarning)
        return simulate(case)


def test_roundtrip_and_xarray(results, tmp_path):
    path = write_results(tmp_path / "r.h5", results, {"case_hash": "abc", "case_toml": "x = 1"})
    back = open_results(path)
    for k, v in results.data.items():
        np.testing.assert_array_equal(back[k], v, err_msg=k)
    assert back.attrs["case_hash"] == "abc"
    from wormti.io.results import read_attrs

    attrs = read_attrs(path)  # the attributes alone, without reading the datasets
    assert attrs["case_hash"] == "abc" and attrs["format"] == "wormti-results"
    with pytest.raises(ResultsError, match="not a wormti optimization file"):
        read_attrs(path, optimization=True)
    ds = xr.open_dataset(path, engine="h5netcdf")
    assert set(ds.dims) >= {"instance", "time_s", "md_m"}
    assert ds["wob_n"].dims == ("instance", "time_s")
    assert ds["max_velocity_m_s"].dims == ("instance", "md_m")
    assert ds["wob_mean_n"].dims == ("instance",)
    np.testing.assert_array_equal(ds["time_s"].values, results.time_s)
    np.testing.assert_array_equal(ds["md_m"].values, results.md_m)
    for name in SCHEMA:
        assert "units" in ds[name].attrs, name
    assert ds["wob_n"].attrs["units"] == "N"
    assert list(ds["arrangement"].values) == ["earthworm", "none"]
    ds.close()


def test_every_dataset_has_units(results, tmp_path):
    path = write_results(tmp_path / "r.h5", results)
    with h5py.File(path) as f:
        for name, obj in f.items():
            assert "units" in obj.attrs, name


def test_delta_wob_against_own_baseline(results):
    d = results.data
    assert d["is_baseline"][1] == 1 and d["baseline_index"][0] == 1
    assert d["delta_wob_n"][0] == d["wob_mean_n"][0] - d["wob_mean_n"][1]
    assert d["delta_wob_n"][1] == 0.0


def test_bad_files(tmp_path):
    with pytest.raises(ResultsError, match="does not exist"):
        open_results(tmp_path / "none.h5")
    junk = tmp_path / "junk.h5"
    junk.write_bytes(b"not hdf5 at all")
    with pytest.raises(ResultsError, match="not a readable wormti results file"):
        open_results(junk)
    other = tmp_path / "other.h5"
    with h5py.File(other, "w") as f:
        f["x"] = 1
    with pytest.raises(ResultsError, match="not a wormti results file"):
        open_results(other)


def test_damaged_and_newer_files_are_refused(results, tmp_path):
    import os

    path = write_results(tmp_path / "r.h5", results)
    assert os.stat(path).st_mode & 0o777 == 0o666 & ~_umask()  # not mkstemp's private 0600
    gone = tmp_path / "gone.h5"
    gone.write_bytes(path.read_bytes())
    with h5py.File(gone, "a") as f:
        del f["wob_n"]
    with pytest.raises(ResultsError, match=r"missing dataset.s. wob_n.; rerun"):
        open_results(gone)
    newer = tmp_path / "newer.h5"
    newer.write_bytes(path.read_bytes())
    with h5py.File(newer, "a") as f:
        f.attrs["format_version"] = 999
    with pytest.raises(ResultsError, match="format version 999, newer.*upgrade wormti"):
        open_results(newer)


def test_failed_write_leaves_nothing(results, tmp_path):
    bad = dict(results.data)
    bad["no_such_dataset"] = np.zeros(3)
    broken = type(results)(results.time_s, results.md_m, bad, results.strings, results.attrs)
    with pytest.raises(KeyError):
        write_results(tmp_path / "r.h5", broken)
    assert list(tmp_path.iterdir()) == []
