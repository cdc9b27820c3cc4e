"""Rotation matrices written out by hand for the tests: an oracle independent of
hipmodel's own (``hipmodel.stress.measured``), shared by the activity and cup tests."""

from __future__ import annotations

import numpy as np


def rx(a):
    """Rotation by ``a`` [rad] about x."""
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def rz(a):
    """Rotation by ``a`` [rad] about z."""
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
