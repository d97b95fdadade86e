"""Drivers that launch YADE, each a subcommand of ``silo-analysis`` (``silo-analysis study``,
``silo-analysis bench``, ...) and also runnable as ``python -m analysis.drivers.<module>``."""


def prog(name: str) -> str:
    """The name a driver's usage line gives: ``silo-analysis <name>``, however it was started."""
    return f"silo-analysis {name}"
