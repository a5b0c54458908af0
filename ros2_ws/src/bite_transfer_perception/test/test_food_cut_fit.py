"""The food left after a bite: the prior cut by a plane (food_cut_fit) against fresh fits.

Scans are synthetic (open3d ray casting from four views about the fork, 0.5 mm depth noise, the
tines removed: synthetic_scans); the bites are the sim person's cut
(bite_transfer_core.geometry.cut.bite) at slanted face planes.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from bite_transfer_core.geometry.cut import bite
from bite_transfer_core.transforms import axis_angle_to_matrix
from bite_transfer_perception.food_cut_fit import CutFit, fit_cut, prefer_cut, signed_distance
from bite_transfer_perception.food_fit import fit_food
from bite_transfer_perception.synthetic_scans import VIEWS4, posed_food, scan


def bitten(model, t_fork_food, tilt_deg: float, depth: float):
    """(rest, T_fork_rest): the food bitten at a face plane tilted ``tilt_deg`` about fork x from
    the fork's +y, ``depth`` [m] behind the food's +y end."""
    n = axis_angle_to_matrix(np.array([1.0, 0.0, 0.0]), math.radians(tilt_deg)) @ np.array([0.0, 1.0, 0.0])
    c = (model.vertices @ t_fork_food[:3, :3].T + t_fork_food[:3, 3])[:, 1].max() - depth
    z = -n  # the mouth's +z points out of the mouth: the bitten side is n . p > c
    x = np.cross([0.0, 0.0, 1.0], z)
    x /= np.linalg.norm(x)
    t_fork_mouth = np.eye(4)
    t_fork_mouth[:3, :3], t_fork_mouth[:3, 3] = np.column_stack([x, np.cross(z, x), z]), n * c
    rest, t_new = bite(model, np.linalg.inv(t_fork_mouth) @ t_fork_food, return_transform=True)
    return rest, t_fork_food @ t_new


def scan_of(model, t, seed=2):
    return scan(model.vertices @ t[:3, :3].T + t[:3, 3], model.faces, VIEWS4, seed)


@pytest.fixture(scope="module")
def prior():
    """A carrot and its fit from a scan of the whole carrot (what the perception saw first)."""
    model, t = posed_food("carrot", None, seed=1)
    return model, t, fit_food(scan_of(model, t, seed=3), VIEWS4)


@pytest.mark.parametrize("tilt, depth", [(25.0, 0.012), (40.0, 0.020), (30.0, 0.035)])
def test_a_slanted_bite_is_the_prior_cut_by_its_plane(prior, tilt, depth):
    model, t, first = prior
    rest, t_rest = bitten(model, t, tilt, depth)
    pts = scan_of(rest, t_rest)
    cut = fit_cut(pts, first.model, first.T_fork_food, VIEWS4)
    assert isinstance(cut, CutFit) and cut.cut
    assert cut.volume == pytest.approx(rest.volume, rel=0.05)       # the prior's own error is 2.7 %
    n, c = cut.plane
    true_n = axis_angle_to_matrix(np.array([1.0, 0.0, 0.0]), math.radians(tilt)) @ np.array([0.0, 1.0, 0.0])
    assert math.degrees(math.acos(min(1.0, float(n @ true_n)))) < 5.0
    # the rest lies on the data: every scanned point within 2 mm of its surface
    rv = cut.model.vertices @ cut.T_fork_food[:3, :3].T + cut.T_fork_food[:3, 3]
    assert np.percentile(np.abs(signed_distance(rv, cut.model.faces, pts)), 95) < 0.0015
    fresh = fit_food(pts, VIEWS4)
    assert prefer_cut(cut, min(fresh.scores.values()))
    assert cut.score < min(fresh.scores.values())  # the cut face explains the cloud better than any primitive


@pytest.mark.parametrize("offset_error", [0.0, 0.003])
def test_a_hinted_bite_plane_is_taken(prior, offset_error):
    """The face plane at the bite (the coordinator's mouth and fork then), its offset up to 3 mm off
    (a head that moved since the mouth was last seen): the cut has the hinted normal."""
    model, t, first = prior
    tilt, depth = 35.0, 0.02
    rest, t_rest = bitten(model, t, tilt, depth)
    n = axis_angle_to_matrix(np.array([1.0, 0.0, 0.0]), math.radians(tilt)) @ np.array([0.0, 1.0, 0.0])
    c = float((model.vertices @ t[:3, :3].T + t[:3, 3])[:, 1].max() - depth)
    hint = (2.0 * n, 2.0 * (c + offset_error))   # (any scale)
    cut = fit_cut(scan_of(rest, t_rest), first.model, first.T_fork_food, VIEWS4, hint=hint)
    assert cut.cut
    assert math.degrees(math.acos(min(1.0, float(cut.plane[0] @ n)))) < 0.1
    assert cut.volume == pytest.approx(rest.volume, rel=0.05)


@pytest.mark.parametrize("hint", [(np.zeros(3), 0.0), (np.array([0.0, math.nan, 1.0]), 0.0), ([1.0, 0.0], 0.0),
                                  (np.array([0.0, 1.0, 0.0]), 5.0), None])
def test_a_bad_hint_is_refused(prior, hint):
    model, t, first = prior
    if hint is None:
        with pytest.raises(ValueError, match="hint"):
            fit_cut(scan_of(model, t), first.model, first.T_fork_food, VIEWS4, hint="plane")
        return
    with pytest.raises(ValueError, match="hint"):
        fit_cut(scan_of(model, t), first.model, first.T_fork_food, VIEWS4, hint=hint)


def test_no_bite_is_the_prior_whole(prior):
    model, t, first = prior
    cut = fit_cut(scan_of(model, t, seed=5), first.model, first.T_fork_food, VIEWS4)
    assert not cut.cut and cut.plane is None
    assert cut.volume == pytest.approx(first.volume)


def test_another_food_or_a_slid_one_goes_to_the_fresh_fit(prior):
    _, t, first = prior
    melon, tm = posed_food("cantaloupe", None, seed=4)
    pts = scan_of(melon, tm)
    cut = fit_cut(pts, first.model, first.T_fork_food, VIEWS4)
    fresh = fit_food(pts, VIEWS4)
    assert fresh.food_type == "cantaloupe" and not prefer_cut(cut, min(fresh.scores.values()))
    model, _ = posed_food("carrot", None, seed=1)
    slid = t.copy()
    slid[1, 3] -= 0.004  # 4 mm down the tines
    rest, t_rest = bitten(model, slid, 25.0, 0.012)
    pts = scan_of(rest, t_rest)
    cut = fit_cut(pts, first.model, first.T_fork_food, VIEWS4)
    assert not prefer_cut(cut, min(fit_food(pts, VIEWS4).scores.values()))


def test_bad_input(prior):
    _, _, first = prior
    with pytest.raises(ValueError, match="points"):
        fit_cut(np.zeros((10, 3)), first.model, first.T_fork_food)
    with pytest.raises(ValueError, match="points"):
        fit_cut(np.full((100, 3), np.nan), first.model, first.T_fork_food)
    with pytest.raises(ValueError, match="density"):
        fit_cut(np.random.default_rng(0).normal(size=(100, 3)) * 0.01, first.model, first.T_fork_food, density=0.0)
    assert not prefer_cut(None, 0.001)
