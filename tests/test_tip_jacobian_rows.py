"""The tip Jacobian formed for a row range only (speed round 4) equals the full Jacobian's rows."""

import numpy as np
from numpy.testing import assert_array_equal

from dbnimit.inference.kinematics import ChainKinematics
from dbnimit.robots import load


def _configurations(chain, count: int = 9) -> np.ndarray:
    rng = np.random.default_rng(3)
    lower = np.where(np.isfinite(chain.lower), chain.lower, -np.pi)
    upper = np.where(np.isfinite(chain.upper), chain.upper, np.pi)
    return rng.uniform(lower, upper, size=(count, chain.n))


def test_chain_state_jacobian_rows_equal_the_full_jacobian_rows():
    chain = load("zora")
    Q = _configurations(chain)
    full = chain.jacobian(Q)
    st = chain.state(Q)
    assert_array_equal(st.jacobian_rows(slice(2, 5)), st.jacobian[2:5])
    fresh = chain.state(Q)
    np.testing.assert_allclose(fresh.jacobian_rows(slice(None)), full, atol=1e-12)


def test_kin_state_take_forms_the_tip_jacobian_of_its_rows_even_nested():
    kin = ChainKinematics(load("zora"))
    Q = _configurations(kin.chain)
    reference = kin.evaluate(Q).Jp
    state = kin.evaluate(Q, spheres=True)
    inner = state.take(2, 8).take(1, 4)  # rows 3 … 5 of the batch
    assert_array_equal(inner.Jp, reference[3:6])
    assert_array_equal(state.take(0, 9).Jw, kin.evaluate(Q).Jw)


def test_chain_state_without_spheres_has_the_same_tip_and_jacobian():
    chain = load("zora")
    Q = _configurations(chain)
    with_spheres, without = chain.state(Q), chain.state(Q, spheres=False)
    assert without.sphere_centers.shape == (len(Q), 0, 3)
    assert_array_equal(without.tip, with_spheres.tip)
    assert_array_equal(without.jacobian, with_spheres.jacobian)
    np.testing.assert_allclose(with_spheres.sphere_centers, chain.sphere_centers(Q), atol=1e-14)
