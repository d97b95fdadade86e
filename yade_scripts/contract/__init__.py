"""The contract between the simulation and the analysis (standard library only).

Imported by YADE's embedded Python (``yade_scripts.sim``) and by the host's
``analysis`` package alike:

* ``params``   ``SiloParams``: every parameter of a run, SI, validated; derived values.
* ``schema``   the run folder: file names, column groups with units, status values.
* ``runfiles`` atomic writing of those files in the schema's format.
* ``words``    ``name=value`` words and study-table cells into ``SiloParams``.
"""
from .params import ParameterError, SiloParams, damping_ratio_from_restitution, rayleigh_time  # noqa: F401
