"""The solids: part graph -> B-rep sweeps (:mod:`.build`), triangle meshes of any B-rep
(:mod:`.mesh`) and print preparation (:mod:`.printing`). Imports the CAD kernel on first use.
"""
