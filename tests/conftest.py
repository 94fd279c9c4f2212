"""Seeded synthetic clouds shared by the tests."""
import pytest

from pairgrasp.synthetic.shapes import box, revolving_body_cloud, sample_surface


@pytest.fixture(scope="session")
def revolving_body():
    """The demo revolving body: 20000 surface points, 0.2 mm noise, metres."""
    return revolving_body_cloud(n=20000, seed=3, noise=0.0002)


@pytest.fixture(scope="session")
def small_box():
    """A 0.04 x 0.12 x 0.07 m box, seen whole: its principal plane is the 0.12 x 0.07 face, and the
    0.07 side fits an 0.085 m gripper (0.9 u = 0.0765 m)."""
    v, f = box((0.04, 0.12, 0.07))
    return sample_surface(v, f, 8000, seed=5, noise=0.0002)
