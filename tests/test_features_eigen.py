import numpy as np
import pytest
from conftest import dyadic
from hypothesis import given, settings
from hypothesis import strategies as st

from terrain_rl import GridSpec, InputError, bin_points
from terrain_rl.features import eigh3, eigvalsh3, grid_features, slope_from_normal

#: ~1e-15 × λmax is what the solver achieves (README); 1e-14 leaves room for eigvalsh's own round-off, while the
#: textbook trigonometric formula misses it by five orders of magnitude on the degenerate spectra.
TOLERANCE = 1e-14


def _reference(matrices):
    return np.linalg.eigvalsh(matrices)[..., ::-1]


def _rotated(rng, diagonals):
    q = np.linalg.qr(rng.normal(size=(len(diagonals), 3, 3)))[0]
    return q @ (np.asarray(diagonals)[:, :, None] * np.eye(3)) @ q.transpose(0, 2, 1)


def test_random_covariances_agree_with_eigvalsh(rng):
    a = rng.normal(size=(5000, 3, 3))
    c = a @ a.transpose(0, 2, 1)
    ours, ref = eigvalsh3(c), _reference(c)
    assert np.all(np.abs(ours - ref) <= TOLERANCE * ref[:, :1])


@pytest.mark.parametrize(
    "spectrum",
    [(1.0, 1e-9, 1e-9), (1.0, 1.0, 1e-12), (1.0, 1.0 + 1e-10, 1.0 - 1e-10), (1.0, 0.0, 0.0), (1.0, 0.5, 0.0),
     (3e-7, 2e-7, 1e-9)],
    ids=["line", "plane", "isotropic", "rank-one", "flat-plane", "tiny"],
)
def test_degenerate_spectra_stay_accurate(rng, spectrum):
    c = _rotated(rng, np.tile(spectrum, (500, 1)))
    ours, ref = eigvalsh3(c), _reference(c)
    assert np.all(np.abs(ours - ref) <= TOLERANCE * ref[:, :1])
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


def test_zero_and_exactly_degenerate_matrices_give_exact_answers():
    eig, normal = eigh3(np.stack([np.zeros((3, 3)), np.diag([2.0, 1.0, 1.0]), np.diag([1.0, 1.0, 3.0]),
                                  np.diag([0.5, 0.5, 0.5])]))
    np.testing.assert_array_equal(eig[0], [0.0, 0.0, 0.0])
    np.testing.assert_array_equal(normal[0], [0.0, 0.0, 1.0])  # no spread: the level-ground convention
    np.testing.assert_allclose(eig[1], [2.0, 1.0, 1.0], rtol=0, atol=1e-15)
    # λ1 = λ2: any unit vector orthogonal to the isolated axis x is a λ2 eigenvector, and it points up
    assert abs(np.linalg.norm(normal[1]) - 1.0) < 1e-15 and abs(normal[1][0]) < 1e-15 and normal[1][2] >= 0
    np.testing.assert_allclose(eig[2], [3.0, 1.0, 1.0], rtol=0, atol=1e-15)
    assert abs(np.linalg.norm(normal[2]) - 1.0) < 1e-15 and abs(normal[2][2]) < 1e-15
    np.testing.assert_array_equal(eig[3], [0.5, 0.5, 0.5])


def test_a_vertical_wall_has_a_horizontal_normal_and_ninety_degrees_of_slope(rng):
    wall = np.column_stack([np.full(300, 1.25), rng.uniform(0, 0.5, 300), rng.uniform(0, 0.5, 300)])
    wall[:, 0] += rng.normal(0, 1e-4, 300)
    f = grid_features(bin_points(wall, GridSpec((1.0, 0.0), 0.5, (1, 1))))
    assert abs(abs(f["normal_x"][0, 0]) - 1.0) < 1e-6 and f["slope"][0, 0] == pytest.approx(np.pi / 2, abs=1e-4)


def test_slope_keeps_its_digits_on_nearly_level_ground(rng):
    # z = 1e-9 · x exactly: a slope of 1e-9 rad, which acos(|nz|) would round to 0 (nz = 1 − 5e-19)
    xy = rng.uniform(0, 0.5, (400, 2))
    tilted = np.column_stack([xy, 1e-9 * xy[:, 0]])
    f = grid_features(bin_points(tilted, GridSpec((0.0, 0.0), 0.5, (1, 1))))
    assert f["slope"][0, 0] == pytest.approx(1e-9, rel=1e-6)


@pytest.mark.parametrize("normal, slope", [((0.0, 0.0, 1.0), 0.0), ((0.0, 0.0, -1.0), 0.0),
                                           ((np.sin(0.35), 0.0, np.cos(0.35)), 0.35), ((0.6, 0.8, 0.0), np.pi / 2),
                                           ((1e-10, 0.0, 1.0), 1e-10), ((0.0, -3.0, 3.0), np.pi / 4)])
def test_slope_from_normal_is_the_angle_to_the_vertical(normal, slope):
    assert slope_from_normal(np.array(normal)) == pytest.approx(slope, rel=1e-12, abs=1e-15)


@pytest.mark.parametrize("theta", [1e-10, 1e-7, 1e-4])
@pytest.mark.parametrize("spectrum", [(3.0, 1.0, 0.5), (3.0, 0.5, 1.0), (0.5, 1.0, 3.0), (1.0, 3.0, 0.5)])
def test_normals_of_nearly_axis_aligned_covariances_keep_full_precision(theta, spectrum):
    # A tiny rotation about x makes the off-diagonal term of the deflated 2 × 2 tiny next to its diagonal
    # difference: only the better-conditioned row of that 2 × 2 gives the normal to full precision.
    c, s = np.cos(theta), np.sin(theta)
    rotation = np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])
    matrix = rotation @ np.diag(spectrum) @ rotation.T
    smallest = rotation[:, int(np.argmin(spectrum))]
    expected = smallest if smallest[2] >= 0 else -smallest
    _, normal = eigh3(matrix)
    np.testing.assert_allclose(normal, expected, rtol=0, atol=1e-13)


def test_the_tie_guard_keeps_nearly_isotropic_eigenvalues_sorted():
    # An input (found by search) where round-off leaves the deflated pair straddling the isolated eigenvalue
    upper = [float.fromhex(h) for h in ("0x1.0000000000000p+0", "0x1.8cb91c3410000p-65", "0x1.cd1fcea1c6615p-53",
                                        "0x1.ffffffffffffdp-1", "-0x1.38c10e038eae0p-59", "0x1.ffffffffffffep-1")]
    m00, m01, m02, m11, m12, m22 = upper
    matrix = np.array([[m00, m01, m02], [m01, m11, m12], [m02, m12, m22]])
    eig, _ = eigh3(matrix)
    assert eig[0] >= eig[1] >= eig[2]
    assert np.all(np.abs(eig - _reference(matrix)) <= TOLERANCE)


@pytest.mark.parametrize("entry", [(0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2)])
def test_one_nan_entry_makes_the_whole_answer_nan(entry):
    matrix = np.diag([3.0, 2.0, 1.0])
    matrix[entry] = matrix[entry[::-1]] = np.nan
    eig, normal = eigh3(matrix)
    assert np.isnan(eig).all() and np.isnan(normal).all()


def test_isotropic_matrices_take_the_level_ground_normal():
    eig, normal = eigh3(np.stack([np.eye(3) * 2.0, np.eye(3) * 1e-300, np.eye(3) * 7e5]))
    np.testing.assert_array_equal(normal, np.tile([0.0, 0.0, 1.0], (3, 1)))
    np.testing.assert_allclose(eig, np.repeat([[2.0], [1e-300], [7e5]], 3, axis=1), rtol=1e-15, atol=0)


def test_a_nan_matrix_does_not_stop_the_batch():
    eig, normal = eigh3(np.stack([np.full((3, 3), np.nan), np.diag([3.0, 2.0, 1.0]), np.eye(3)]))
    assert np.isnan(eig[0]).all()
    np.testing.assert_allclose(eig[1:], [[3.0, 2.0, 1.0], [1.0, 1.0, 1.0]], rtol=0, atol=1e-15)


def test_exact_lines_and_planes_never_get_negative_variances(rng):
    # Points exactly on a line (λ1 = λ2 = 0) or a tilted plane (λ2 = 0): round-off may put the computed zero a hair
    # below 0, but a variance is never negative, and neither is any saliency built from them.
    cells = []
    for k in range(60):
        t = rng.uniform(0, 1, 30)
        direction = rng.normal(size=3)
        line = np.outer(t, direction / np.linalg.norm(direction)) * 0.4
        u, v = rng.uniform(0, 0.45, 30), rng.uniform(0, 0.45, 30)
        a, b = rng.uniform(-1, 1, 2)
        plane = np.column_stack([u, v, a * u + b * v])
        cells += [line - line.min(axis=0) + [0.5 * k, 0.0, 0.0], plane + [0.5 * k, 0.5, 0.0]]
    f = grid_features(bin_points(np.vstack(cells), GridSpec((0.0, 0.0), 0.5, (2, 60))), fill=False)
    for name in ("lambda0", "lambda1", "lambda2", "scatter", "linear", "surface"):
        assert np.nanmin(f[name]) >= 0.0, name
