"""The simulation, in YADE's embedded Python (imports ``yade``).

* ``scene``      the one scene builder: materials, walls, grains, engines, contact-law accessors.
* ``packing``    fill, settle and cache the packing.
* ``discharge``  the discharge: the scene from the packing, the sample, the loop and its hooks, the files.
* ``recorders``  what a sample logs, one recorder per column group of ``contract/schema.py``.
* ``loop``       the stop rules (one table, ``schema.STOP_REASONS``), the progress line, the signal.
* ``run_folder`` one run's folder: start, resume, refuse another run's folder, rerun beside a complete one.
* ``probes``     read-only views of the scene (grain states, forces, contacts).
* ``sidecar``    provenance and the first ``meta.json``.
"""
