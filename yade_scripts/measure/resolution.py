"""How well a run resolves its contacts in time (numpy only): the run's own accuracy indicators.

A run can be stable and still wrong: with e = 0.95 the contact damping hides the energy that
too long a step creates, and the guard (``measure.guard``) sees nothing.  So every run measures
its resolution and writes it to ``meta.json`` (``resolution``) and to the progress line:

* **steps per Hertz contact at the largest impact speed seen**, grain-grain and grain-wall.
  For each real contact at a sample, with normal overlap delta, Hertz constant kno
  (F = kno delta^1.5), normal approach speed v_n and reduced mass m*, the energy-equivalent
  impact speed is v_eq = sqrt(v_n^2 + 0.8 kno delta^2.5 / m*) (the approach speed of a
  collision with this contact's kinetic plus elastic normal energy), its peak overlap
  delta* = (1.25 m* v_eq^2 / kno)^0.4 and its duration t_c = 2.94 delta* / v_eq (Hertz; Johnson,
  Contact Mechanics, 1985, eq. 11.24).  Steps per contact = t_c / dt.  An enduring contact
  (v_n = 0) counts as the collision whose peak is its present overlap.  The samples catch
  the collisions in progress at that moment (a collision lasts about 0.1 ms, a sample comes
  every 2.5 ms), so "seen" means seen at a sample.
* the largest overlap / d (the guard stops at ``max_overlap_fraction``; this records it);
* the largest energy growth that the guard measures: max over samples of
  -W_d / |W_g| (the all-grains balance), 0 when the dissipation never went negative;
* the fraction of the sampled contacts with fewer than ``COUNT_BELOW_STEPS`` steps.

``THRESHOLDS`` (``contract.accuracy``) are where the time-step bench on steady flow
(``results/benchmarks/steady/README.md``) measured the error in Q, rho_o/rho_b and W_d/Q to
leave ``ACCURACY`` (see ``flags``).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..contract.accuracy import ACCURACY, COUNT_BELOW_STEPS, HERTZ_DURATION, THRESHOLDS, hertz_steps  # noqa: F401


def contact_steps(delta, kno, vn, reduced_mass, dt: float):
    """(steps per contact, energy-equivalent impact speed [m/s]) of each contact (arrays).

    ``delta`` overlap [m] (> 0), ``kno`` Hertz constant [N/m^1.5], ``vn`` normal relative
    speed [m/s], ``reduced_mass`` m* [kg] (m/2 grain-grain, m grain-wall), ``dt`` [s].
    """
    delta = np.asarray(delta, float)
    kno = np.asarray(kno, float)
    m = np.asarray(reduced_mass, float)
    v2 = np.asarray(vn, float) ** 2 + 0.8 * kno * delta ** 2.5 / m
    speed = np.sqrt(v2)
    peak = (1.25 * m * v2 / kno) ** 0.4
    with np.errstate(divide="ignore", invalid="ignore"):
        tc = np.where(speed > 0, HERTZ_DURATION * peak / speed, np.inf)
    return tc / dt, speed


def contact_part(delta, kno, vn, reduced_mass, wall, dt: float) -> dict:
    """One sample's indicators over the contacts given (``ResolutionLedger.add_parts``): how many,
    how many under ``COUNT_BELOW_STEPS``, the largest overlap, the fewest steps and the largest speed
    of the grain-grain and the grain-wall contacts (``wall``: bool array)."""
    delta = np.asarray(delta, float)
    part = {"seen": int(delta.size), "under": 0, "max_overlap": 0.0,
            "min_steps": {"grain_grain": math.inf, "grain_wall": math.inf},
            "max_speed": {"grain_grain": 0.0, "grain_wall": 0.0}}
    if not delta.size:
        return part
    steps, speed = contact_steps(delta, kno, vn, reduced_mass, dt)
    wall = np.asarray(wall, bool)
    part["under"] = int(np.count_nonzero(steps < COUNT_BELOW_STEPS))
    part["max_overlap"] = float(delta.max())
    for kind, sel in (("grain_grain", ~wall), ("grain_wall", wall)):
        if sel.any():
            part["min_steps"][kind] = float(steps[sel].min())
            part["max_speed"][kind] = float(speed[sel].max())
    return part


@dataclass
class ResolutionLedger:
    """Running extremes of the indicators over a run (kept in checkpoints)."""

    dt: float
    grain_diameter: float
    contacts_seen: int = 0
    contacts_under: int = 0
    samples: int = 0
    min_steps: dict = field(default_factory=lambda: {"grain_grain": math.inf, "grain_wall": math.inf})
    max_speed: dict = field(default_factory=lambda: {"grain_grain": 0.0, "grain_wall": 0.0})
    max_overlap_m: float = 0.0
    max_energy_growth: float = 0.0

    def add_contacts(self, delta, kno, vn, reduced_mass, wall) -> None:
        """One sample's real contacts; ``wall`` marks grain-wall contacts (bool array)."""
        self.add_parts([contact_part(delta, kno, vn, reduced_mass, wall, self.dt)])

    def add_parts(self, parts) -> None:
        """One sample's contacts as the parts of ``contact_part`` (one per subdomain of a decomposed
        scene, each over the contacts it counts): counts summed, extremes taken, so the ledger is the
        one ``add_contacts`` keeps from every contact at once."""
        self.samples += 1
        for q in parts:
            if not q["seen"]:
                continue
            self.contacts_seen += q["seen"]
            self.contacts_under += q["under"]
            self.max_overlap_m = max(self.max_overlap_m, q["max_overlap"])
            for kind in ("grain_grain", "grain_wall"):
                self.min_steps[kind] = min(self.min_steps[kind], q["min_steps"][kind])
                self.max_speed[kind] = max(self.max_speed[kind], q["max_speed"][kind])

    def add_energy(self, dissipated: float, gravity_work: float) -> None:
        """The guard's balance at one sample (all grains): a negative dissipation is growth."""
        if gravity_work and math.isfinite(dissipated):
            self.max_energy_growth = max(self.max_energy_growth, -dissipated / abs(gravity_work))

    def summary(self) -> dict:
        """The indicators, ``meta.json`` ``resolution`` (the flags added by ``flags``)."""
        def finite(x):
            return None if not math.isfinite(x) else x
        fewest = min(self.min_steps.values())
        return {"timestep_s": self.dt, "samples": self.samples, "contacts_sampled": self.contacts_seen,
                "min_steps_per_contact": finite(fewest),
                "min_steps_grain_grain": finite(self.min_steps["grain_grain"]),
                "min_steps_grain_wall": finite(self.min_steps["grain_wall"]),
                "max_impact_speed_grain_grain_m_per_s": self.max_speed["grain_grain"],
                "max_impact_speed_grain_wall_m_per_s": self.max_speed["grain_wall"],
                "max_overlap_fraction": self.max_overlap_m / self.grain_diameter,
                "max_energy_growth": self.max_energy_growth,
                "count_below_steps": COUNT_BELOW_STEPS,
                "fraction_under_steps": self.contacts_under / self.contacts_seen if self.contacts_seen else 0.0}

    def progress_text(self) -> str:
        s = self.summary()
        steps = s["min_steps_per_contact"]
        return (f"res {steps:.1f} steps/contact, overlap {100 * s['max_overlap_fraction']:.2f} % d"
                if steps is not None else "res: no contacts yet")


def flags(summary: dict, thresholds: dict | None = None) -> list:
    """The indicators of ``summary`` past their thresholds, each as a sentence naming both.

    Empty when the run resolved its contacts well enough for ``ACCURACY``.  A summary without
    contacts (nothing sampled) is not flagged on steps.
    """
    th = dict(THRESHOLDS, **(thresholds or {}))
    out = []
    steps = summary.get("min_steps_per_contact")
    if steps is not None and steps < th["min_steps_per_contact"]:
        out.append(f"min_steps_per_contact = {steps:.2f} < {th['min_steps_per_contact']:g} (a contact at "
                   f"{max(summary['max_impact_speed_grain_grain_m_per_s'], summary['max_impact_speed_grain_wall_m_per_s']):.3f} m/s "
                   f"is under-resolved: reduce timestep_fraction)")
    if summary["max_overlap_fraction"] > th["max_overlap_fraction"]:
        out.append(f"max_overlap_fraction = {summary['max_overlap_fraction']:.4f} > {th['max_overlap_fraction']:g} "
                   "(grains too soft for this load: raise young_modulus)")
    if summary["max_energy_growth"] > th["max_energy_growth"]:
        out.append(f"max_energy_growth = {summary['max_energy_growth']:.2e} > {th['max_energy_growth']:g} of the "
                   "gravity work (energy from the integration: reduce timestep_fraction)")
    if summary["fraction_under_steps"] > th["fraction_under_steps"]:
        out.append(f"fraction_under_steps = {summary['fraction_under_steps']:.4f} > {th['fraction_under_steps']:g} "
                   f"(contacts with fewer than {summary['count_below_steps']:g} steps)")
    return out
