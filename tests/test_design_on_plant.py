"""The controller design figures of SPEC section 5, computed on the plant module's own
linearisation (svdp_gym.analysis) instead of the thesis' printed transfer functions."""
import math

import numpy as np
import pytest

from baselines.controllers import CONTROLLER_DESIGNS
from baselines.design import LinearPlant, VISCOUS_FRICTION_N_S_M, design_figures
from svdp_gym import analysis as an
from svdp_gym import plant as pl
from svdp_gym.tables import interp1
from tests.test_baselines import PUBLISHED, assert_matches_published

RPM = 2.0 * math.pi / 60.0


@pytest.fixture(scope="module")
def plants():
    model = pl.compile_model()
    mass = interp1(model.tables.position_grid_m, model.tables.equivalent_mass_kg, 0.650)
    plus = an.linearize(an.steady_state(0.650, 2500 * RPM, model=model), model).simplified()
    op_minus = an.pressure_controlled_steady_state(0.650, -2500 * RPM, 25e5, model=model)
    minus = an.linearize(op_minus, model, spool_for_gain=0.35, pump_slope="speed_magnitude").simplified()
    return {
        "positive": LinearPlant(g11=plus.transfer_function(0, 0), equivalent_mass_kg=mass,
                                viscous_friction_n_s_m=VISCOUS_FRICTION_N_S_M["positive"]),
        "negative": LinearPlant(g11=minus.transfer_function(0, 0), g12=minus.transfer_function(0, 1),
                                g21=minus.transfer_function(1, 0), g22=minus.transfer_function(1, 1),
                                equivalent_mass_kg=mass, viscous_friction_n_s_m=VISCOUS_FRICTION_N_S_M["negative"]),
    }


@pytest.fixture(scope="module")
def figures(plants):
    return {name: design_figures(name, plants[d.direction]) for name, d in CONTROLLER_DESIGNS.items()}


@pytest.mark.parametrize("name,loop,attr,published,kind", PUBLISHED)
def test_design_figures_on_the_plant_linearisation(figures, name, loop, attr, published, kind):
    assert_matches_published(getattr(getattr(figures[name], loop), attr), published, kind)


def test_every_loop_is_stable_on_the_plant_linearisation(figures):
    for name, f in figures.items():
        assert f.velocity.gain_margin_db > 0 and f.velocity.phase_margin_deg > 0, name
        assert f.position.phase_margin_deg > 0, name
        assert np.isfinite(f.velocity.bandwidth_rad_s), name
