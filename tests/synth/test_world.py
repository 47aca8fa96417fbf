import numpy as np
from affine import Affine

from autoseg.synth.world import ROOF, TREES, World, crown_profile, inside_footprint


def test_crown_profile_rounds_stand_edges():
    trees = np.zeros((40, 40), bool)
    trees[5:35, 5:35] = True
    p = crown_profile(trees, 1.0, radius_m=4.0)
    assert p[20, 20] == 1.0 and p[0, 0] == 1.0  # stand interior and open ground untouched
    row = p[20, 5:20]
    assert row[0] == 0.0 and row[1] < 0.2  # the outermost pixel stays on the ground
    assert np.all(np.diff(row) >= -1e-6) and row[5] > 0.97  # rises monotonically over ~4 m


def test_truth_dsm_has_no_canopy_walls():
    world = World.from_seed(2, extent_m=3000.0)
    e0, n0 = world.origin
    layers = world.evaluate(Affine(1.0, 0, e0 - 300, 0, -1.0, n0 + 700), (600, 600))
    trees = layers.material == TREES
    assert 0.05 < trees.mean() < 0.8
    height = layers.dsm - layers.dem
    step = np.abs(np.diff(height, axis=1))
    low = (height < 1.0) & ~trees  # open ground (grass, fields, roads, water)
    edge = (trees[:, 1:] & low[:, :-1]) | (low[:, 1:] & trees[:, :-1])
    # no wall at a stand edge: the outermost tree pixels are on the ground, the crown rises inside
    stand = np.percentile(height[trees], 50)
    assert stand > 12.0
    assert np.percentile(step[edge], 99) < 1.0


def test_walls_rise_inside_the_footprint():
    roof = np.zeros((12, 12), bool)
    roof[3:9, 2:10] = True
    lift = inside_footprint(roof, 1.0)
    assert lift[3:9, 2].max() == 0.0 and lift[3, 2:10].max() == 0.0  # outermost ring on the ground
    assert lift[4:8, 3:9].min() == 1.0 and lift[0, 0] == 1.0


def test_raised_surfaces_carry_their_class():
    world = World.from_seed(0, extent_m=3000.0)
    e0, n0 = world.origin
    layers = world.evaluate(Affine(1.0, 0, e0 - 100, 0, -1.0, n0 + 500), (500, 500))
    height = layers.dsm - layers.dem
    roofs = layers.material == ROOF
    assert roofs.any()
    raised = height > 3.0
    # the raised neighbours of open ground are trees or roofs, never the ground pixel itself
    assert set(np.unique(layers.material[raised])) <= {TREES, ROOF}
