"""Every numeric tolerance and limit of the CAD side, in one place.

Values are plain module constants that callers pass on explicitly; nothing here is
mutated at run time. Lengths are millimetres.
"""

#: Smallest and largest profile size (radius, width, height) a part may have, mm.
MIN_SIZE_MM = 0.01
MAX_SIZE_MM = 10_000.0

#: Limits on the arrays of one part: trajectory points and scale frames.
MIN_POINTS = 2
MAX_POINTS = 1000
MIN_FRAMES = 2
MAX_FRAMES = 1000
MAX_PARTS = 200

#: A trajectory point may lie this far from its plane, relative to the trajectory's size.
PLANARITY_REL = 1e-6
#: Points of a straight (``line``) trajectory may leave the line by this much, relative.
COLLINEAR_REL = 1e-6
#: Consecutive trajectory points closer than this (relative) are duplicates.
DUPLICATE_POINT_REL = 1e-9
#: ``world_from_camera`` rotation must be orthonormal within this.
ROTATION_TOL = 1e-6

#: Self-intersection guard: the profile's in-plane half-extent times the path curvature
#: must stay below this (1.0 is the fold point; the margin keeps the offset surface regular).
MAX_CURVATURE_EXTENT = 0.98
#: Samples along a trajectory for the curvature / proximity / scale-law checks.
PATH_SAMPLES = 400
#: The interpolated scale law must stay above this fraction of its largest value.
MIN_SCALE_FRACTION = 1e-3

#: Tessellation for STL/3MF/GLB: linear deflection relative to the part's bounding-box
#: diagonal (clamped to an absolute range) and angular deflection in radians.
MESH_DEFLECTION_REL = 5e-4
MESH_DEFLECTION_MIN_MM = 0.002
MESH_DEFLECTION_MAX_MM = 0.5
MESH_ANGULAR_RAD = 0.1
#: Vertices closer than this fraction of the deflection are merged into one.
MESH_MERGE_REL = 1e-3
