"""What a run measures, as plain numpy functions on arrays (no YADE import).

The simulation (``yade_scripts.sim``) gathers arrays from the scene and calls these;
the unit tests call them on made-up arrays.

* ``energy``   kinetic and potential energy of the grains inside, the balance (Approach 2).
* ``crossings`` the system above the orifice plane and the ledger of its crossings.
* ``removals`` the ledger of grains removed below the removal plane.
* ``pressure`` wall stress per band, base stress, mean vertical stress in the bottom grains.
* ``profile``  velocity and packing fraction by radius on the orifice plane.
* ``column``   bulk density of the settled column.
* ``guard``    the stability guard: stop with the cause instead of writing garbage.
"""
