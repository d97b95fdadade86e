"""The simulation, in YADE's embedded Python (imports ``yade``).

* ``scene``     the one scene builder: materials, walls, grains, engines, contact-law accessors.
* ``packing``   fill, settle and cache the packing.
* ``discharge`` the run loop: step, sample (through ``yade_scripts.measure``), write.
* ``sidecar``   provenance and the first ``meta.json``.
"""
