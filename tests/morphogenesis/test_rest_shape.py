"""Fixed cells keep their ancestor's form: growth without division acts on the rest shape the
ancestor gave, not toward a blob (issue 14, Figure 4)."""

from dataclasses import replace

import numpy as np
import pytest
import trimesh
from scipy.spatial import cKDTree

from toolkit.io import read_mesh
from toolkit.morphogenesis import Genotype, grow
from toolkit.phylogenesis.features import measure

ANCESTORS = "stimuli/ancestors"


def _still(**growth: float) -> Genotype:
    """The default genes without division, death or organs: an ancestor's own cells grow."""
    g = Genotype()
    off = {name: replace(getattr(g, name), enabled=False)
           for name in ("division", "death", "elongation", "flattening", "invagination")}
    return replace(g, growth=replace(g.growth, **growth), **off)


@pytest.mark.parametrize("name", ["cactus", "diamond"])
def test_ridges_and_facets_keep_their_curvature_under_plasticity(request, name):
    # The rest shape follows the grown one (plasticity 0.2), but only by the change: averaging
    # the rest itself wore the cactus's ribs to half their curvature in ten cycles.
    ancestor = read_mesh(request.config.rootpath / ANCESTORS / f"{name}.obj")
    grown = grow(_still(enabled=False), cycles=10, rng=0, start=ancestor).mesh
    kept = measure(grown)["curvature_std"] / measure(ancestor)["curvature_std"]
    assert kept >= 0.9, kept


def test_a_stretched_tip_does_not_pull_itself_out(request):
    # Growth everywhere pushes the whole surface out alike; the gourd's stem tip used to run
    # away (its stretched cells deepened their own rest), seven times further than the rest.
    gourd = read_mesh(request.config.rootpath / ANCESTORS / "gourd.obj")
    grown = grow(_still(rate=0.0, basal=0.004), cycles=10, rng=0, start=gourd).mesh
    moved = np.linalg.norm(grown.vertices - gourd.vertices, axis=1)
    assert moved.max() < 2.5 * np.median(moved), (moved.max(), np.median(moved))


@pytest.mark.parametrize("name", ["gourd", "diamond", "mask", "apple", "rock", "cactus"])
def test_an_ancestor_whose_cells_do_not_grow_stays_as_it_is(request, name):
    # Relaxation, bending and contact all act relative to the ancestor's own cells: where it
    # sat among its neighbours, its sharpest corners, how close its walls were. Evening its
    # cells out instead moved the apple and the rock by 2.6 % and 2.3 % of their extent in
    # ten cycles of no growth at all, which ate half of a generation's 5 % budget.
    ancestor = read_mesh(request.config.rootpath / ANCESTORS / f"{name}.obj")
    still = _still(enabled=False)
    still = replace(still, movement=replace(still.movement, enabled=False))
    grown = grow(still, cycles=10, rng=0, start=ancestor).mesh
    moved = np.linalg.norm(grown.vertices - ancestor.vertices, axis=1).max()
    assert moved < 0.005 * measure(ancestor)["extent"], moved


@pytest.mark.parametrize("name", ["apple", "rock"])
def test_determinate_growth_stops_at_its_share_of_the_extent(request, name):
    # growth.most: fixed cells slow once they have grown half of it and stop at it. Growth
    # everywhere (basal) for ten cycles would move the surface 10 % of the extent; with a
    # limit of 3 % nearly all of it stays within 4.5 %. Relaxation can still carry a thin
    # part a little further as its base swells (the apple's stem tip: 6 %).
    ancestor = read_mesh(request.config.rootpath / ANCESTORS / f"{name}.obj")
    extent = measure(ancestor)["extent"]
    # The ancestor's surface, densely sampled (edges subdivided three times).
    dense = trimesh.Trimesh(ancestor.vertices, ancestor.faces, process=False)
    for _ in range(3):
        dense = dense.subdivide()
    surface = cKDTree(dense.vertices)

    def away(**growth: float) -> np.ndarray:
        genes = _still(rate=0.0, basal=0.02, **growth)
        genes = replace(genes, movement=replace(genes.movement, enabled=False))
        grown = grow(genes, cycles=10, rng=0, start=ancestor).mesh
        return surface.query(grown.vertices)[0] / extent

    free, limited = away(), away(most=0.03)
    assert np.percentile(free, 99) > 0.09
    assert np.percentile(limited, 99) < 0.045 and limited.max() < 0.07
