"""Stance validation and classification (section III, section VI)."""

import math

import numpy as np
import pytest

from solver import Stance, StanceError
from solver.stance import MAX_CONTACTS
from tests.stances import PAPER

FLAT = [[0, 0, 1]] * 3
TRI = [[0, 0, 0], [1, 0, 0], [0, 1, 0]]


def contact(p, n, mu=None):
    c = {"position": p, "normal": n}
    if mu is not None:
        c["mu"] = mu
    return c


@pytest.mark.parametrize(
    "data, field, words",
    [
        ({"contacts": [contact([math.nan, 0, 0], [0, 0, 1])]}, "/contacts/0/position", "finite"),
        ({"contacts": [contact([0, 0, 0], [0, 0, 1]), contact([0, math.inf, 0], [0, 0, 1])]}, "/contacts/1/position", "finite"),
        ({"contacts": [contact([0, 0, 0], [0, 0, 0])]}, "/contacts/0/normal", "zero length"),
        ({"contacts": [contact([0, 0, 0], [0, 0, math.nan])]}, "/contacts/0/normal", "finite"),
        ({"contacts": [contact([0, 0, 0], [0, 0, 1], -0.1)]}, "/contacts/0/mu", ">= 0"),
        ({"contacts": [contact([0, 0, 0], [0, 0, 1], math.nan)]}, "/contacts/0/mu", "finite"),
        ({"contacts": [contact([0, 0, 0], [0, 0, 1])], "mu": -1}, "/mu", ">= 0"),
        ({"contacts": [contact([0, 0, 0], [0, 0, 1])] * (MAX_CONTACTS + 1)}, "/contacts", "at most"),
        ({"contacts": []}, "/contacts", "non-empty"),
        ({"contacts": [contact([0, 0], [0, 0, 1])]}, "/contacts/0/position", "3 numbers"),
        ({"contacts": [contact([0, 0, 0], [0, 0, 1])], "weight": 1e30}, "/weight", "weight"),
        ({"contacts": [contact([0, 0, 0], [0, 0, 1])], "weight": 0}, "/weight", "weight"),
        ({"contacts": [contact([1e9, 0, 0], [0, 0, 1])]}, "/contacts/0/position", "exceeds"),
        ({"contacts": [contact([0, 0, 0], [0, 0, 1])], "colour": "red"}, "/colour", "unknown"),
        ({"contacts": [{"position": [0, 0, 0], "normal": [0, 0, 1], "x": 1}]}, "/contacts/0/x", "unknown"),
        ({"contacts": [{"position": [0, 0, 0]}]}, "/contacts/0/normal", "missing"),
        ({"contacts": [contact([0, 0, 0], ["a", 0, 1])]}, "/contacts/0/normal", "3 numbers"),
        ({"contacts": [contact([0, 0, 0], [0, 0, 1], True)]}, "/contacts/0/mu", "number"),
    ],
)
def test_bad_input_names_the_field(data, field, words):
    with pytest.raises(StanceError) as exc:
        Stance.from_dict(data)
    assert exc.value.field == field
    assert words in str(exc.value)


def test_normals_are_normalised_and_arrays_frozen():
    st = Stance(TRI, [[0, 0, 5], [0, 3, 4], [1, 0, 0]], 0.5)
    np.testing.assert_allclose(np.linalg.norm(st.normals, axis=1), 1.0)
    np.testing.assert_allclose(st.normals[1], [0, 0.6, 0.8])
    with pytest.raises(ValueError):
        st.positions[0, 0] = 1.0


def test_tangent_frames_are_right_handed():
    rng = np.random.default_rng(1)
    n = rng.normal(size=(50, 3))
    st = Stance(rng.normal(size=(50, 3)), n, 0.3)
    s, t = st.tangents
    np.testing.assert_allclose(np.cross(s, t), st.normals, atol=1e-12)
    np.testing.assert_allclose(np.einsum("ij,ij->i", s, st.normals), 0, atol=1e-12)


def test_quasi_flat_threshold():
    # A contact tilted by exactly atan(mu) still has the vertical on its cone boundary.
    mu = 0.5
    tilt = math.atan(mu)
    n_in = [math.sin(tilt * 0.999), 0, math.cos(tilt * 0.999)]
    n_out = [math.sin(tilt * 1.001), 0, math.cos(tilt * 1.001)]
    st = Stance(TRI, [n_in, n_out, [0, 0, 1]], mu)
    assert st.quasi_flat_contacts.tolist() == [True, False, True]
    assert not st.quasi_flat


def test_paper_stance_classification():
    st = Stance.from_dict(PAPER)
    assert st.quasi_flat_contacts.tolist() == [True, True, False]
    assert st.tame
    point, n_o = st.base_plane
    np.testing.assert_allclose(n_o, [0, 0, 1], atol=1e-12)
    assert len(st.support_polygon) == 3


def test_tameness_three_contacts_matches_section_iii():
    # A cone reaching past the base plane (tilt + atan(mu) > 90 deg) makes the stance not tame.
    st = Stance(TRI, [[0, 0, 1], [0, 0, 1], [1, 0, 0.05]], 0.3)
    assert not st.tame
    assert Stance(TRI, FLAT, 0.3).tame
    # Collinear contacts have no base plane and are not tame.
    col = Stance([[0, 0, 0], [1, 0, 0], [2, 0, 0]], FLAT, 0.3)
    assert col.base_plane is None and not col.tame


def test_tameness_ceiling_contact_is_not_tame():
    st = Stance([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0.3, 0.3, 1]], [[0, 0, 1]] * 3 + [[0, 0, -1]], 0.5)
    assert not st.tame


def test_request_options_are_accepted_and_roundtrip():
    data = dict(PAPER, method="socp", tolerance=1e-5, directions=16)
    st = Stance.from_dict(data)
    again = Stance.from_dict(st.to_dict())
    np.testing.assert_array_equal(again.positions, st.positions)
    np.testing.assert_array_equal(again.mu, st.mu)


def test_support_polygon_degenerate_cases():
    assert Stance([[1, 2, 3]], [[0, 0, 1]]).support_polygon.tolist() == [[1.0, 2.0]]
    seg = Stance([[0, 0, 0], [2, 0, 0], [1, 0, 5]], FLAT, 0.5).support_polygon
    assert sorted(seg[:, 0].tolist()) == [0.0, 2.0]


def test_tameness_on_floats_is_the_array_test_bit_for_bit():
    """The plain-float path of is_tame (k <= 4) decides as the array path on every stance, at the threshold too.

    Random stances, and the same stances with the mu of the contact-edge pair closest to its threshold
    set within a few ulps of it (the others' mu tiny): there the last digit of the torque's cosine
    decides, so a sum taken in another order than numpy's flips some answers.
    """
    from solver.classification import GEOMETRY_TOL, _is_tame_arrays, _is_tame_floats, support_hull
    from tests.stances import random_stance

    rng = np.random.default_rng(2026)
    seen = {True: 0, False: 0}
    for i in range(400):
        k = 3 + i % 2
        st = Stance.from_dict(random_stance(rng, k=k, max_tilt_deg=60.0))
        x, n = st.positions, st.normals
        hull = support_hull(x, st.centroid, st.scale)
        if hull is None:
            continue
        mus = [st.mu]
        # the cosines exactly as the array path computes them
        a, b = x[hull], x[np.concatenate((hull[1:], hull[:1]))]
        axis = b - a
        inside = x[hull, :2].mean(axis=0)
        sigma = np.sign(axis[:, 0] * (inside[1] - a[:, 1]) - axis[:, 1] * (inside[0] - a[:, 0]))
        r = x[None, :, :] - a[:, None, :]
        ax = axis[:, None, :]
        w = np.stack((ax[..., 1] * r[..., 2] - ax[..., 2] * r[..., 1], ax[..., 2] * r[..., 0] - ax[..., 0] * r[..., 2],
                      ax[..., 0] * r[..., 1] - ax[..., 1] * r[..., 0]), axis=-1)
        length = np.sqrt((w * w).sum(axis=-1))
        with np.errstate(invalid="ignore", divide="ignore"):
            cos = np.where(length > GEOMETRY_TOL * st.scale**2, sigma[:, None] * (w * n[None]).sum(axis=-1) / length, 2.0)
        e, c = np.unravel_index(np.argmin(cos), cos.shape)
        target = float(cos[e, c]) - GEOMETRY_TOL
        if 0.01 < target < 0.99:
            mu0 = target / math.sqrt(1 - target * target)
            for steps in range(-6, 7):
                mu = np.full(k, 1e-3)
                mu[c] = mu0 + steps * math.ulp(mu0)
                mus.append(mu)
        for mu in mus:
            want = _is_tame_arrays(x, n, np.asarray(mu), st.scale, hull)
            got = _is_tame_floats(x.tolist(), n.tolist(), [float(v) for v in mu], st.scale, hull.tolist())
            assert got == want, (i, mu)
            seen[want] += 1
    assert seen[True] > 200 and seen[False] > 200  # both answers, many at the threshold
