"""The longer target: four fresh seeds of the precision scene against the golden spread (CI runs it).

The same check as test_precision.py with n = 4 seeds: the tier's two (reused when both files
run in one session, as in `make test`) and two more.  With the measured sd it detects the
changes stated in golden/precision.json (``detectable_change_long``); gravity x 1.1025
(+5 % in Q) is the demonstration (results/benchmarks/regression_power).
"""
import pytest

from precision import LONG_SEEDS, QUANTITIES, load_golden, run_seeds, stats, z_fail, z_scores

pytestmark = [pytest.mark.yade, pytest.mark.long]


@pytest.fixture(scope="module")
def golden():
    return load_golden()


@pytest.fixture(scope="module")
def long_target(precision_root, golden):
    return z_scores([stats(f) for f in run_seeds(precision_root, LONG_SEEDS, jobs=2)], golden)


@pytest.mark.parametrize("quantity", QUANTITIES)
def test_four_fresh_seeds_agree_with_the_golden_spread(long_target, golden, quantity):
    mean, z = long_target[quantity]
    g = golden["quantities"][quantity]
    limit = z_fail(golden["n"])
    assert abs(z) < limit, (f"{quantity} = {mean:.5g} (mean of seeds {LONG_SEEDS}) against golden {g['mean']:.5g} "
                             f"+- {g['sd']:.2g}: z = {z:+.2f}, beyond {limit:.2f}; a change of "
                             f"{100 * (mean / g['mean'] - 1):+.1f} %")
