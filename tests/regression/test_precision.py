"""The regression tier's flow-rate check: two fresh seeds of steady flow against the golden spread.

Q, rho_o/rho_b, the bulk and core packing fractions and W_d/Q of the precision scene
(precision.py: steady flow, 1600 grains, 0.5 s, about 1100 exits per run), each as the mean
of two seeds that the golden file never saw, against the golden mean of 12 seeds with their
measured sd: fail when |z| > 4.02 (precision.z_fail: Student's t, 11 dof, 1 % false alarms over the five).  The sizes this detects with 95 %
probability are in golden/precision.json (``detectable_change_tier``) and in the closing
note of #19; the demonstration with gravity x 1.21 (+10 % in Q) is results/benchmarks/regression_power.
"""
import os

import pytest

from precision import QUANTITIES, TIER_SEEDS, load_golden, run_seeds, stats, z_fail, z_scores

pytestmark = pytest.mark.yade


@pytest.fixture(scope="module")
def golden():
    return load_golden()


@pytest.fixture(scope="module")
def tier(precision_root, golden):
    return z_scores([stats(f) for f in run_seeds(precision_root, TIER_SEEDS, jobs=2)], golden)


@pytest.mark.parametrize("quantity", QUANTITIES)
def test_two_fresh_seeds_agree_with_the_golden_spread(tier, golden, quantity):
    mean, z = tier[quantity]
    g = golden["quantities"][quantity]
    limit = z_fail(golden["n"])
    assert abs(z) < limit, (f"{quantity} = {mean:.5g} (mean of seeds {TIER_SEEDS}) against golden {g['mean']:.5g} "
                             f"+- {g['sd']:.2g} (sd of {golden['n']} seeds): z = {z:+.2f}, beyond {limit:.2f}; "
                             f"a change of {100 * (mean / g['mean'] - 1):+.1f} %")
