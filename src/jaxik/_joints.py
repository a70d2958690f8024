"""The joint types, as the integers `Arm.joint_types` holds (types are data)."""

HINGE, PRISMATIC, BALL = 0, 1, 2
