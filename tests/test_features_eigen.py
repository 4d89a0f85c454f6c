import numpy as np
import pytest
from conftest import dyadic
from hypothesis import given, settings
from hypothesis import strategies as st

from terrain_rl import GridSpec, InputError, bin_points
from terrain_rl.features import eigh3, eigvalsh3, grid_features, saliencies


def _reference(matrices):
    return np.linalg.eigvalsh(matrices)[..., ::-1]


def _rotated(rng, diagonals):
    q = np.linalg.qr(rng.normal(size=(len(diagonals), 3, 3)))[0]
    return q @ (np.asarray(diagonals)[:, :, None] * np.eye(3)) @ q.transpose(0, 2, 1)


def test_random_covariances_agree_with_eigvalsh(rng):
    a = rng.normal(size=(5000, 3, 3))
    c = a @ a.transpose(0, 2, 1)
    ours, ref = eigvalsh3(c), _reference(c)
    assert np.all(np.abs(ours - ref) <= 1e-9 * ref[:, :1])


@pytest.mark.parametrize(
    "spectrum",
    [(1.0, 1e-9, 1e-9), (1.0, 1.0, 1e-12), (1.0, 1.0 + 1e-10, 1.0 - 1e-10), (1.0, 0.0, 0.0), (1.0, 0.5, 0.0),
     (3e-7, 2e-7, 1e-9)],
    ids=["line", "plane", "isotropic", "rank-one", "flat-plane", "tiny"],
)
def test_degenerate_spectra_stay_accurate(rng, spectrum):
    c = _rotated(rng, np.tile(spectrum, (500, 1)))
    ours, ref = eigvalsh3(c), _reference(c)
    assert np.all(np.abs(ours - ref) <= 1e-9 * ref[:, :1])
    assert np.all(np.diff(ours, axis=1) <= 0)


def test_normal_is_the_plane_normal(rng):
    tilt = np.radians(20)
    normal_true = np.array([np.sin(tilt), 0, np.cos(tilt)])
    u = np.array([np.cos(tilt), 0, -np.sin(tilt)])
    v = np.array([0, 1.0, 0])
    noise = 1e-3 * rng.normal(size=(400, 1)) * normal_true
    pts = rng.uniform(-1, 1, (400, 1)) * u + rng.uniform(-1, 1, (400, 1)) * v + noise
    eig, normal = eigh3(np.cov(pts.T, bias=True))
    assert abs(abs(normal @ normal_true) - 1) < 1e-5 and normal[2] > 0


def test_identity_and_nan(rng):
    eig, normal = eigh3(np.stack([np.eye(3) * 2.0, np.full((3, 3), np.nan)]))
    np.testing.assert_allclose(eig[0], [2, 2, 2])
    assert np.isnan(eig[1]).all() and np.isnan(normal[1]).all()
    with pytest.raises(InputError, match="3 × 3"):
        eigh3(np.ones((4, 2, 2)))


def test_saliencies_definition():
    s = saliencies(np.array([[3.0, 2.0, 0.5]]))
    assert s["scatter"][0] == 0.5 and s["linear"][0] == 1.0 and s["surface"][0] == 1.5
    n = saliencies(np.array([[4.0, 2.0, 1.0]]), normalize=True)
    assert n["linear"][0] == 0.5


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_roughness_is_translation_invariant(seed):
    rng = np.random.default_rng(seed)
    points = dyadic(rng.normal(size=(2000, 3)) * [1, 1, 0.05])
    offset = dyadic(rng.uniform(-1e5, 1e5, size=3), bits=0)
    grid = GridSpec((-4.0, -4.0), 0.5, (16, 16))
    moved_grid = GridSpec((grid.origin[0] + offset[0], grid.origin[1] + offset[1]), 0.5, (16, 16))
    a = grid_features(bin_points(points, grid))["roughness"]
    b = grid_features(bin_points(points + offset, moved_grid))["roughness"]
    np.testing.assert_array_equal(np.isnan(a), np.isnan(b))
    scale = np.nanmax(grid_features(bin_points(points, grid))["lambda0"])
    assert np.nanmax(np.abs(a - b)) <= 1e-9 * scale
