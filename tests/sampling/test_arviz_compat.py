"""The arviz adapter: the same numbers and the same file under arviz 0.2x and 1.x."""

from __future__ import annotations

import numpy as np
import pytest
import xarray as xr

from bayesupdate.sampling import arviz_compat as ac

# R-hat, bulk and tail ESS of DRAWS, computed with arviz 0.23.4 (numpy 1.26) and
# arviz 1.3 (arviz-stats 1.3.3, numpy 2.5): equal to 1e-15
RHAT = [1.0553833561206856, 1.0820204819610653]
ESS_BULK = [126.30834879104162, 80.3801362762448]
ESS_TAIL = [327.3197451630345, 102.50654289761594]


def draws() -> np.ndarray:
    """8 chains x 40 draws x 2 parameters, slowly mixing (a fixed data set, not a test draw)."""
    gen = np.random.default_rng(0)
    return np.cumsum(gen.normal(size=(8, 40, 2)), axis=1) * 0.1 + gen.normal(size=(8, 40, 2))


def test_rhat_and_ess_are_arviz_s_in_either_version():
    x = draws()
    np.testing.assert_allclose(ac.split_rhat(x), RHAT, rtol=1e-12)
    np.testing.assert_allclose(ac.ess(x), ESS_BULK, rtol=1e-12)
    np.testing.assert_allclose(ac.ess(x, "tail"), ESS_TAIL, rtol=1e-12)
    # one parameter: (chain, draw) in, a scalar out
    assert ac.split_rhat(x[..., 0]) == pytest.approx(RHAT[0], rel=1e-12)
    with pytest.raises(ValueError, match="bulk"):
        ac.ess(x, "mean")


def test_too_short_or_constant_chains_give_nan_not_an_error(rng):
    short = rng.normal(size=(8, 3, 2))
    assert np.all(np.isnan(ac.split_rhat(short))) and np.all(np.isnan(ac.ess(short)))
    assert np.all(np.isnan(ac.split_rhat(np.ones((8, 20, 2)))))


def test_container_round_trip(tmp_path, rng):
    x = rng.normal(size=(4, 10))
    extra = xr.Dataset({"mean": ("parameter", [1.0])}, coords={"parameter": ["a"]})
    built = ac.build_posterior(
        {"posterior": {"a": x}, "sample_stats": {"lp": -x}, "observed_data": {"f": [1.0, 2.0]},
         "prior": None},
        dims={"f": ["test_mode"]}, attrs={"posterior": {"tau": np.array([1.5, 2.5]), "n": 3}},
        extra={"laplace": extra})
    path = tmp_path / "p.nc"
    ac.write_netcdf(built, path)
    back = ac.read_netcdf(path)
    assert ac.group_names(back) == ["posterior", "sample_stats", "observed_data", "laplace"]
    post = ac.group(back, "posterior")
    assert post["a"].dims == ("chain", "draw")
    np.testing.assert_array_equal(post["a"].values, x)
    np.testing.assert_array_equal(post.attrs["tau"], [1.5, 2.5])
    assert post.attrs["n"] == 3
    np.testing.assert_array_equal(ac.group(back, "sample_stats")["lp"].values, -x)
    assert ac.group(back, "observed_data")["f"].dims == ("test_mode",)
    assert list(ac.group(back, "laplace")["parameter"].values) == ["a"]
    path.unlink()  # read_netcdf closed the file; the container holds the data
    np.testing.assert_array_equal(ac.group(back, "posterior")["a"].values, x)
