"""The pieces a decomposed scene samples with (``yade_scripts.parallel``) against the serial ones.

Under MPI the grains stay on the workers that own them; the master keeps the ledgers from what the
workers send.  Each piece must give, from the workers' shares, exactly what the serial code gives
from every grain: the crossings from the grains whose side changed, the guard's verdict from a few
rows, the put-back positions and random state from free heights asked in batches, the resolution
ledger from per-subdomain parts.  Exactly means equal, not close: the run folder of an MPI run is
compared with the serial one's to round-off, and these ledgers have no round-off to spend.
"""
import copy

import numpy as np
import pytest

from yade_scripts.measure import feed
from yade_scripts.measure.crossings import PlaneLedger
from yade_scripts.measure.guard import SimulationUnstable, check_positions, position_extremes
from yade_scripts.measure.resolution import ResolutionLedger, contact_part

M, I, G, T = 1.309e-6, 1.309e-13, 9.81, 2.5e-3


def _flow(rng, n, samples):
    """Heights, velocities and angular velocities of n grains over samples: falling, some back up."""
    z = rng.uniform(-1e-3, 3e-3, n)
    out = []
    for _ in range(samples):
        vz = rng.normal(-0.2, 0.15, n)
        z = z + vz * T
        pos = np.column_stack([rng.normal(0, 1e-3, n), rng.normal(0, 1e-3, n), z])
        vel = np.column_stack([rng.normal(0, 0.05, n), rng.normal(0, 0.05, n), vz])
        out.append((pos, vel, rng.normal(0, 20, (n, 3))))
    return out


def test_crossings_from_the_changed_grains_are_the_crossings_from_every_grain():
    rng = np.random.default_rng(3)
    n = 400
    ids = np.sort(rng.choice(10000, n, replace=False))
    flow = _flow(rng, n, 12)
    z0 = flow[0][0][:, 2]
    serial, split = PlaneLedger(ids, z0, M, I, G), PlaneLedger(ids, z0, M, I, G)
    z_prev = z0.copy()
    crossed = 0
    for k, (pos, vel, ang) in enumerate(flow[1:], start=1):
        serial.update(k * T, T, ids, pos, vel, ang)
        ch = np.nonzero((pos[:, 2] > 0) != (z_prev > 0))[0]          # what the owners find and send
        crossed += len(ch)
        split.record_changed(k * T, T, ids[ch], pos[ch], vel[ch], ang[ch], z_prev[ch])
        z_prev = pos[:, 2].copy()
    assert crossed > 50
    assert split.rows == serial.rows
    assert (split.kinetic_out, split.momentum_z_out, split.net_out) == \
        (serial.kinetic_out, serial.momentum_z_out, serial.net_out)
    assert split.inside == serial.inside


def test_a_crossing_of_a_grain_the_ledger_does_not_hold_is_an_error():
    led = PlaneLedger([1, 2], [1e-3, 1e-3], M, I, G)
    pos = np.array([[0.0, 0.0, -1e-4]])
    with pytest.raises(ValueError, match="grain 9"):
        led.record_changed(T, T, [9], pos, np.zeros((1, 3)), np.zeros((1, 3)), [1e-3])


KW = dict(wall_circumradius=6e-3, grain_radius=5e-4, orifice_halfspan=2.5e-3, column_top=1e-2, grain_diameter=1e-3)


def _verdict(pos):
    try:
        check_positions(pos, 0.1, "dt", **KW)
    except SimulationUnstable as exc:
        return str(exc)
    return None


@pytest.mark.parametrize("spoil", ["none", "outside", "through", "flown", "nan", "two_through"])
def test_the_guard_says_of_a_few_rows_what_it_says_of_every_grain(spoil):
    rng = np.random.default_rng(5)
    pos = np.column_stack([rng.uniform(-4e-3, 4e-3, 500), rng.uniform(-4e-3, 4e-3, 500), rng.uniform(1e-4, 9e-3, 500)])
    if spoil == "outside":
        pos[17] = (6.8e-3, 0.0, 2e-3)
    elif spoil == "through":
        pos[40] = (4.5e-3, 0.0, -2e-4)
    elif spoil == "two_through":
        pos[40], pos[41] = (4.5e-3, 0.0, -2e-4), (-4.5e-3, 0.0, -1e-4)
    elif spoil == "flown":
        pos[3, 2] = 0.05
    elif spoil == "nan":
        pos[99, 1] = np.nan
    whole = _verdict(pos)
    parts = [position_extremes(q, grain_radius=KW["grain_radius"], orifice_halfspan=KW["orifice_halfspan"])
             for q in (pos[:150], pos[150:420], pos[420:])]
    assert sum(len(q) for q in parts) <= 12
    assert _verdict(np.vstack(parts)) == whole
    assert (whole is None) == (spoil == "none")


def _column(rng, n=300, radius=5e-4):
    return np.column_stack([rng.uniform(-4e-3, 4e-3, n), rng.uniform(-4e-3, 4e-3, n), rng.uniform(radius, 8e-3, n)])


def _draws(state, rng):
    """How many draws take a generator from ``state`` to ``rng``'s state."""
    c = np.random.default_rng()
    c.bit_generator.state = state
    for k in range(10000):
        if c.bit_generator.state == rng.bit_generator.state:
            return k
        c.random()
    raise AssertionError("more than 10000 draws")


@pytest.mark.parametrize("ceiling", [0.03, 8.4e-3])       # the second rejects most candidates
def test_put_backs_asked_in_batches_are_the_put_backs_from_the_grains(ceiling):
    rng = np.random.default_rng(11)
    col = _column(rng)
    room = dict(radius=5e-4, inner_radius=5.4e-3, gap=1e-4, ceiling=ceiling)
    a, b = np.random.default_rng([1, 12]), np.random.default_rng([1, 12])
    a.random(), b.random()
    start = copy.deepcopy(a.bit_generator.state)
    asked = []

    def heights(xy):            # two owners' free heights, the column's the larger
        asked.append(len(xy))
        return np.maximum([feed.free_height(x, y, col[:120], 5e-4) for x, y in xy],
                          [feed.free_height(x, y, col[120:], 5e-4) for x, y in xy])
    for n in (1, 7, 3):
        want = feed.place(a, col, n, **room)
        got = feed.place(b, np.zeros((0, 3)), n, heights=heights, **room)
        assert np.array_equal(got, want)
        assert a.bit_generator.state == b.bit_generator.state
    assert max(asked) <= 2 * 7 + 4
    if ceiling < 0.01:          # rejected candidates replayed, over more than one batch
        assert _draws(start, a) > 4 * 11 and len(asked) > 3


def test_no_room_asked_in_batches_is_the_same_error():
    col = _column(np.random.default_rng(2))
    room = dict(radius=5e-4, inner_radius=5.4e-3, gap=1e-4, ceiling=1e-3, tries=20)
    with pytest.raises(feed.FeedError, match="after 20 random positions"):
        feed.place(np.random.default_rng(0), np.zeros((0, 3)), 2,
                   heights=lambda xy: [feed.free_height(x, y, col, 5e-4) for x, y in xy], **room)


def test_the_resolution_ledger_from_parts_is_the_ledger_from_every_contact():
    rng = np.random.default_rng(8)
    dt, m = 2e-7, 1.309e-6
    whole, split = ResolutionLedger(dt, 1e-3), ResolutionLedger(dt, 1e-3)
    for _ in range(5):
        n = 900
        delta = rng.uniform(1e-8, 1e-5, n)
        kno = np.full(n, 3e4)
        vn = rng.normal(0, 0.3, n)
        wall = rng.random(n) < 0.2
        mass = np.where(wall, m, 0.5 * m)
        whole.add_contacts(delta, kno, vn, mass, wall)
        cut = [0, 0, 300, 650, n]          # an empty share, as a worker with no contact
        split.add_parts([contact_part(delta[a:b], kno[a:b], vn[a:b], mass[a:b], wall[a:b], dt)
                         for a, b in zip(cut[:-1], cut[1:])])
    split.add_parts([contact_part([], [], [], [], [], dt)])
    whole.add_contacts(np.zeros(0), np.zeros(0), np.zeros(0), np.zeros(0), np.zeros(0, bool))
    assert split.summary() == whole.summary()
    assert whole.summary()["contacts_sampled"] == 4500 and copy.deepcopy(split) == split
