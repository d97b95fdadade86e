"""Reading run folders (the output schema of ``yade_scripts/contract/schema.py``)."""
