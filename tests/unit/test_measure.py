"""The simulation's measurement functions (yade_scripts.measure) on arrays with known answers."""
import math

import numpy as np
import pytest

from yade_scripts.measure.column import bulk_density
from yade_scripts.measure.energy import EnergyBalance, grain_energies
from yade_scripts.measure.removals import RemovalLedger, leaving
from yade_scripts.measure.pressure import (band_normal_forces, band_stresses, downward_force, bottom_sigma_zz,
                                           pressure_row)
from yade_scripts.measure.profile import OrificeProfile

M, I, G = 1.309e-6, 1.309e-13, 9.81


def test_grain_energies_are_the_sums_of_the_textbook_formulas():
    rng = np.random.default_rng(0)
    pos, vel, ang = rng.normal(size=(3, 50, 3))
    u, kt, kr = grain_energies(pos, vel, ang, M, I, G)
    assert u == pytest.approx(sum(M * G * z for z in pos[:, 2]), rel=1e-12)
    assert kt == pytest.approx(sum(0.5 * M * (v @ v) for v in vel), rel=1e-12)
    assert kr == pytest.approx(sum(0.5 * I * (w @ w) for w in ang), rel=1e-12)


def test_energy_balance_closes_with_what_left_and_what_is_stored():
    bal = EnergyBalance(potential0=10.0)
    first = bal.row(10.0, 0.0, 0.0, 1.0, 0.5, 1e-6, 0.0, 0.0)
    assert first["dissipated_cum_J"] == 0.0 and first["gravity_work_cum_J"] == 0.0
    bal.set_reference(first)                               # E_in(0) = 1.5 J
    # grains fell: U inside 6 J, those removed had 1 J of U where they left and carried out 0.5 J
    row = bal.row(6.0, 0.4, 0.1, 1.2, 0.3, 2e-6, 0.5, 1.0)
    assert row["gravity_work_cum_J"] == pytest.approx(3.0)        # 10 - 6 - 1
    assert row["dissipated_cum_J"] == pytest.approx(3.0 - 0.5 - (2.0 - 1.5))
    assert row["kinetic_out_cum_J"] == 0.5 and row["max_overlap_m"] == 2e-6


def test_exit_ledger_keeps_every_grain_once_and_its_totals():
    led = RemovalLedger(M, I, G)
    pos = np.array([[0, 0, -3.1e-3], [1e-4, 0, -3.5e-3]])
    vel = np.array([[0, 0, -0.5], [0.1, 0, -0.6]])
    ang = np.array([[10.0, 0, 0], [0, 0, 0]])
    led.record(0.1, pos, vel, ang)
    led.record(0.2, pos[:1], vel[:1], ang[:1])
    assert len(led) == 3 and [r[0] for r in led.rows] == [0.1, 0.1, 0.2]
    kin = sum(r[2] + r[3] for r in led.rows)
    assert led.kinetic_out == pytest.approx(kin, rel=1e-15)
    assert led.rows[0][2] == pytest.approx(0.5 * M * 0.25) and led.rows[0][3] == pytest.approx(0.5 * I * 100)
    assert led.potential_at_exit == pytest.approx(M * G * (2 * -3.1e-3 - 3.5e-3))
    assert leaving(pos, 3.2e-3).tolist() == [False, True]


def test_wall_band_forces_and_stresses():
    # four facets on the x and y axes, outward normals; two bands of 2 mm
    normals = np.array([[1.0, 0], [-1.0, 0], [0, 1.0], [0, -1.0]])
    forces = np.array([[2.0, 0, 5], [-1.0, 0, 0], [0, 3.0, 0], [0.5, -4.0, 0]])
    f = band_normal_forces(forces, normals, [0, 0, 1, 1], 2)
    assert f == pytest.approx([3.0, 7.0])
    s = band_stresses(f, [0.0, 2e-3, 4e-3], 5e-3)
    assert s == pytest.approx([3.0 / (2 * math.pi * 5e-3 * 2e-3), 7.0 / (2 * math.pi * 5e-3 * 2e-3)])
    assert downward_force([-1.0, -2.0, 0.5]) == pytest.approx(2.5)
    row = pressure_row(f, 2.5, 100.0, column_height=4e-3, silo_radius=5e-3, base_area=7e-5, silo_area=7.85e-5,
                       grain_diameter=1e-3)
    assert row["wall_sigma_rr_mean_Pa"] == pytest.approx(10.0 / (2 * math.pi * 5e-3 * 4e-3))
    assert row["base_sigma_zz_annulus_Pa"] == pytest.approx(2.5 / 7e-5)
    assert row["base_force_per_silo_area_Pa"] == pytest.approx(2.5 / 7.85e-5)
    assert row["bottom_sigma_zz_grains_Pa"] == 100.0 and row["base_force_N"] == 2.5


def test_band_grain_stress_counts_each_grain_in_its_own_band():
    from yade_scripts.measure.pressure import band_grain_stresses
    z = np.array([0.5e-3, 1.5e-3, 2.5e-3, 2.6e-3, 5e-3])
    szz = np.array([-1.0, -2.0, -3.0, -4.0, -9.0])
    s = band_grain_stresses(z, szz, [0.0, 2e-3, 4e-3], grain_volume=1e-9, silo_area=1e-4)
    assert s == pytest.approx([3e-9 / (1e-4 * 2e-3), 7e-9 / (1e-4 * 2e-3)])


def test_bottom_stress_counts_only_the_grains_between_the_base_and_rs():
    z = np.array([-1e-3, 0.0, 2e-3, 4.99e-3, 5e-3, 8e-3])
    szz = np.array([-100.0, -1.0, -2.0, -3.0, -50.0, -60.0])     # tension positive: compressed grains < 0
    vol, rs, area = 5.2e-10, 5e-3, math.pi * 25e-6
    s = bottom_sigma_zz(z, szz, grain_volume=vol, silo_radius=rs, silo_area=area, column_height=20e-3,
                        grain_diameter=1e-3)
    assert s == pytest.approx(6.0 * vol / (area * rs))
    # a column lower than Rs: the layer is the column
    s2 = bottom_sigma_zz(z, szz, grain_volume=vol, silo_radius=rs, silo_area=area, column_height=3e-3,
                         grain_diameter=1e-3)
    assert s2 == pytest.approx(6.0 * vol / (area * 3e-3))


def test_orifice_profile_recovers_a_known_velocity_field_and_packing():
    do, d = 4e-3, 1e-3
    prof = OrificeProfile(do, "circle", d)
    rng = np.random.default_rng(2)
    n = 4000
    r = 0.5 * do * np.sqrt(rng.uniform(size=n))                 # uniform over the disc
    a = rng.uniform(0, 2 * math.pi, n)
    pos = np.column_stack([r * np.cos(a), r * np.sin(a), rng.uniform(-0.4 * d, 0.4 * d, n)])
    vel = np.column_stack([np.zeros(n), np.zeros(n), -(1.0 - (2 * r / do) ** 2)])    # v(r) = 1 - (r/Ro)^2
    for _ in range(2):
        prof.add(pos, vel)
    rows = prof.rows()
    assert rows[0]["r_low_m"] == 0.0 and rows[-1]["r_high_m"] == pytest.approx(0.5 * do)
    for row in rows:
        rm = 0.5 * (row["r_low_m"] + row["r_high_m"])
        assert row["velocity_z_down_m_per_s"] == pytest.approx(1 - (2 * rm / do) ** 2, abs=0.05)
    phi_expected = n * math.pi / 6 * d ** 3 / (math.pi * (0.5 * do) ** 2 * d)
    phi = [row["packing_fraction"] for row in rows]
    assert np.mean(phi) == pytest.approx(phi_expected, rel=0.1)
    assert sum(row["grain_samples"] for row in rows) == 2 * n


def test_bulk_density_of_a_known_stack():
    # grains at every 1 mm in z, 10 per layer, in a 1 cm^2 silo: 10 grains per 1e-6 m^3
    z = np.repeat(np.arange(0.5e-3, 20e-3, 1e-3), 10)
    rho = bulk_density(z, top=20e-3, grain_diameter=1e-3, grain_mass=M, silo_area=1e-4)
    assert rho == pytest.approx(10 * M / (1e-4 * 1e-3), rel=1e-9)


def test_packing_fraction_profile_conserves_volume_and_finds_the_surface():
    from yade_scripts.measure.column import core_packing_fraction, free_surface_height, packing_fraction_profile
    rng = np.random.default_rng(4)
    r, area = 0.5e-3, 1e-4
    # a random "column": 600 grains uniform in z over [r, 12 mm - r]: phi = 600 V / (A 11 mm + ...)
    z = rng.uniform(r, 12e-3 - r, 600)
    c, phi = packing_fraction_profile(z, grain_radius=r, silo_area=area, top=12e-3, dz=0.25e-3)
    vol = 600 * 4 / 3 * math.pi * r ** 3
    assert np.sum(phi) * area * 0.25e-3 == pytest.approx(vol, rel=1e-9)       # every grain's volume, once
    zs, pb = free_surface_height(c, phi, grain_diameter=2 * r)
    assert pb == pytest.approx(vol / (area * 11e-3), rel=0.08)
    assert zs == pytest.approx(12e-3, abs=0.5e-3)
    pos = np.column_stack([np.zeros(600), np.zeros(600), z])
    core = core_packing_fraction(pos, grain_radius=r, silo_radius=6e-3, surface=zs, grain_diameter=2 * r)
    assert core == pytest.approx(np.sum((z > 2e-3) & (z < zs - 2e-3)) * 4 / 3 * math.pi * r ** 3
                                 / (math.pi * 4e-3 ** 2 * (zs - 4e-3)), rel=1e-9)     # r < Rs - 2d = 4 mm


def test_orifice_region_packing_fraction_counts_centres_in_the_cylinder_above_the_orifice():
    from yade_scripts.measure.column import orifice_region_packing_fraction
    r, do = 0.5e-3, 4e-3
    # a cubic lattice of spacing 1 mm fills r < Do, z < Do with about pi Do^3 / (1 mm)^3 centres
    g = np.arange(-10, 11) * 1e-3 + 0.5e-3
    x, y, z = np.meshgrid(g, g, np.arange(0, 10) * 1e-3 + 0.5e-3, indexing="ij")
    pos = np.column_stack([x.ravel(), y.ravel(), z.ravel()])
    phi = orifice_region_packing_fraction(pos, grain_radius=r, orifice_diameter=do)
    assert phi == pytest.approx(np.pi / 6, rel=0.05)          # simple cubic: pi/6
    assert orifice_region_packing_fraction(pos[pos[:, 2] > do], grain_radius=r, orifice_diameter=do) == 0.0
