"""The image side of autosweep: everything from pixels to part graphs.

Depends on :mod:`autosweep_cad` (for the part graph); never the other way round.
"""
