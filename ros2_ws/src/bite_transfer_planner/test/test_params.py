"""params.py: the Table II defaults and validation naming the field."""

import math

import pytest
from bite_transfer_core.geometry.mouth import MouthModel
from bite_transfer_planner.params import PlannerParams


def test_params_table_ii_defaults_and_validation():
    p = PlannerParams()
    assert (p.n_samples, p.n_clusters, p.efficiency_root, p.alpha, p.r_up, p.r_down, p.r_side,
            p.beta_e, p.beta_c, p.gamma_c) == (150, 15, 3.0, 1.0, 1.5, 1.0, 1.0, 1.0, 10.0, 10.0)
    assert (p.ray_grid_n, p.ray_grid_m) == (16, 16)
    with pytest.raises(ValueError, match="alpha"):
        PlannerParams(alpha=0.0)
    with pytest.raises(ValueError, match="beta_c"):
        PlannerParams(beta_c=-1.0)
    with pytest.raises(ValueError, match="mouth_width"):
        PlannerParams(mouth_width=math.nan)
    with pytest.raises(ValueError, match="n_clusters"):
        PlannerParams(n_samples=10, n_clusters=15)
    assert p.with_(beta_e=5.0).beta_e == 5.0


def test_mouth_model_from_params():
    m = MouthModel.from_params(PlannerParams())
    assert (m.width, m.height, m.depth) == (0.055, 0.045, 0.06)
