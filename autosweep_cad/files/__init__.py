"""The files: STEP, STL, 3MF and GLB (:mod:`.export`), the photo's texture on the meshes
(:mod:`.texture`) and the parametric scripts (:mod:`.scripts`), all written atomically.
"""
