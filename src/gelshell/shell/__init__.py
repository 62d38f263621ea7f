"""Discrete Kirchhoff-Love shell: stencil topology and one-element kinematics.

Theory: docs/theory.md#shell-kinematics.
"""
