"""Layout of the flat inputs and outputs of the generated dynamics kernels.

Shared by the derivation (:mod:`planner.dynamics.derive`, which needs SymPy) and
the numeric code (which must not).
"""

__all__ = ["INERTIAL", "LEG_GEOMETRY", "N_LEG_OUT", "N_PLATFORM_OUT"]

# Layout of the flat inputs of the generated kernels (also the docs of the generated files).
LEG_GEOMETRY = (
    "joint_x",
    "joint_y",
    "joint_z",  # platform joint in K, m
    "axis_x",
    "axis_y",
    "axis_z",  # revolute axis: in N (revolute at motor) or in K (spherical at motor)
    "mode",  # IK branch, +1 or -1
)
INERTIAL = (
    "link_length",
    "mass_motor",
    "mass_link",
    "mass_platform",
    "link_i11",
    "link_i22",
    "link_i33",
    "link_i12",
    "link_i13",
    "link_i23",
    "platform_i11",
    "platform_i22",
    "platform_i33",
    "platform_i12",
    "platform_i13",
    "platform_i23",
    "gravity",
)
# Output layout of a leg kernel: M (36, row-major), c (6), g (6), J rows of the leg (12).
N_LEG_OUT = 36 + 6 + 6 + 12
N_PLATFORM_OUT = 36 + 6 + 6
