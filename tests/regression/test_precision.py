"""The flow-rate checks: fresh seeds of steady flow against the golden spread (precision.py).

Q, rho_o/rho_b, the bulk and core packing fractions and W_d/Q of the precision scene
(steady flow, 1600 grains, 0.5 s, about 1200 exits per run), each as the mean of seeds that
the golden file never saw, against the golden mean of 20 seeds with their measured sd: fail
when |z| > 3.58 (precision.z_fail: Student's t, 19 dof, 1 % false alarms over the five).

* the regression tier: two seeds (one per core);
* the longer target (marker ``long``): five seeds, the tier's two (reused within a session)
  and three more.

What each detects with 95 % probability is ``precision.detectable`` of the golden sd (README); the
demonstration on changes of known size is results/benchmarks/regression_power.
"""
import pytest

from precision import LONG_SEEDS, QUANTITIES, TIER_SEEDS, check, load_golden

pytestmark = pytest.mark.yade


@pytest.fixture(scope="module")
def golden():
    return load_golden()


@pytest.fixture(scope="module")
def tier(precision_root, golden):
    return check(precision_root, TIER_SEEDS, golden)


@pytest.fixture(scope="module")
def long_target(precision_root, golden, tier):       # after the tier: its two runs are reused
    return check(precision_root, LONG_SEEDS, golden)


@pytest.mark.parametrize("quantity", QUANTITIES)
def test_two_fresh_seeds_agree_with_the_golden_spread(tier, quantity):
    assert tier[quantity] is None, tier[quantity]


@pytest.mark.long
@pytest.mark.parametrize("quantity", QUANTITIES)
def test_five_fresh_seeds_agree_with_the_golden_spread(long_target, quantity):
    assert long_target[quantity] is None, long_target[quantity]
