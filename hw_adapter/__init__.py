"""Streaming set-points to the two-axis motor controllers; arrives with issue 6."""
