"""The serial reference of the exact serial-MPI comparison (YADE's Python; no MPI import).

``silo_run.py clear_contacts=1`` runs ``SerialRun``; ``mpi=1 clear_contacts=1`` clears the same
way before the split (``mpi_run.MpiDischargeRun``).
"""
from __future__ import annotations

from yade.wrapper import Omega

from ..sim.discharge import DischargeRun

O = Omega()


class ClearedStart:
    """Drop every contact's history when the first interval starts (``clear_contacts=1``).

    The split of a scene loses part of its contacts' shear history (``mpi_probe/README.md``); a
    serial run and an MPI run that both start their discharge from fresh contacts follow one
    trajectory to round-off for a while, which is what the exact comparison test needs.  Sample 0
    is taken before, on the intact contacts.
    """

    clear_contacts = False

    def _clear_once(self) -> None:
        if self.clear_contacts and not getattr(self, "_cleared", False):
            O.interactions.clear()
            self._cleared = True


class SerialRun(ClearedStart, DischargeRun):
    """The serial run with ``clear_contacts`` (the reference of the exact comparison).

    Its overlaps come from the contact forces, as the MPI run's must (``probes.contact_energies``),
    so that the comparison tests the decomposition, not the two overlap definitions (which agree
    to 1e-5 in the normal energy of a flowing column).
    """

    OVERLAP_FROM_FORCE = True

    def _step(self) -> None:
        self._clear_once()
        super()._step()
