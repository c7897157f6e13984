"""MSL's rigid workspace cylinder: inside, outside, on the edges, configurable."""
from __future__ import annotations

import numpy as np
import pytest

from fuzzy import FuzzyInputError, WorkspaceCylinder, in_rigid_workspace


def test_default_is_msl():
    c = WorkspaceCylinder()
    assert (c.diameter_m, c.height_m, c.centre_ahead_m) == (0.80, 1.00, 1.05)


def test_inside_outside_and_edges():
    pts = np.array([
        [0.0, 1.05, 0.0],       # on the axis
        [0.40, 1.05, 0.0],      # on the side surface (radius 0.4)
        [0.0, 0.65, 0.0],       # nearest edge, towards the rover
        [0.0, 1.45, 0.0],       # farthest edge
        [0.0, 1.05, 0.50],      # top face
        [0.0, 1.05, -0.50],     # bottom face
        [0.41, 1.05, 0.0],      # just outside the side
        [0.0, 0.64, 0.0],       # just in front of it
        [0.0, 1.05, 0.51],      # above
        [0.0, -1.05, 0.0],      # behind the rover
        [0.29, 1.05 + 0.29, 0.0],   # inside diagonally (r = 0.41 > 0.4? no: 0.41) -> outside
    ])
    assert list(in_rigid_workspace(pts)) == [True, True, True, True, True, True, False, False, False, False, False]
    assert in_rigid_workspace(np.array([0.1, 1.0, 0.2])) is np.True_


def test_configurable():
    c = WorkspaceCylinder(diameter_m=0.5, height_m=0.2, centre_ahead_m=0.6, centre_right_m=0.1, base_z_m=0.0)
    assert list(in_rigid_workspace([[0.1, 0.6, 0.1], [0.1, 0.6, -0.01], [0.36, 0.6, 0.1], [0.0, 1.05, 0.1]], c)) == \
        [True, False, False, False]


def test_bad_input():
    with pytest.raises(FuzzyInputError, match="shape"):
        in_rigid_workspace(np.zeros((3, 2)))
    with pytest.raises(FuzzyInputError, match="not finite"):
        in_rigid_workspace([[0, 1, np.nan]])
    with pytest.raises(FuzzyInputError, match="diameter_m"):
        WorkspaceCylinder(diameter_m=-1)
