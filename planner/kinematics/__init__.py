"""Kinematics of the planarly actuated robot: inverse, forward, Jacobians, margins."""
