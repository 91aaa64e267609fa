"""The chapter-7 design figures computed on the plant module's own linearisation
(svdp_gym.plant.analysis, ``studies.linear_plants.plant_linearisation``) instead of the thesis' printed
transfer functions (eq. 5.26, 5.27). ``python -m studies.thesis_design --plant`` prints them."""
import numpy as np
import pytest

from baselines.designs import CONTROLLER_DESIGNS
from studies.linear_plants import plant_linearisation
from studies.thesis_design import design_figures
from tests.test_baselines import PUBLISHED, assert_matches_published

pytestmark = pytest.mark.slow  # the two linearisations take 5-8 s

PLANT_TOLERANCES = {"gm": 0.5, "pm": 1.5, "bw": 0.10}
"""Largest deviations measured on the linearisation: 0.09 dB (cons+ and cons- velocity GM),
0.47 deg (cons+ velocity PM), 7.1 % (cons- pressure loop crossover and bandwidth)."""


@pytest.fixture(scope="module")
def figures():
    plants = plant_linearisation()
    return {name: design_figures(name, plants[d.direction]) for name, d in CONTROLLER_DESIGNS.items()}


@pytest.mark.parametrize("name,loop,attr,published,kind", PUBLISHED)
def test_design_figures_on_the_plant_linearisation(figures, name, loop, attr, published, kind):
    assert_matches_published(getattr(getattr(figures[name], loop), attr), published, kind, PLANT_TOLERANCES)


def test_every_loop_is_stable_on_the_plant_linearisation(figures):
    for name, f in figures.items():
        assert f.velocity.gain_margin_db > 0 and f.velocity.phase_margin_deg > 0, name
        assert f.position.phase_margin_deg > 0, name
        assert np.isfinite(f.velocity.bandwidth_rad_s), name
