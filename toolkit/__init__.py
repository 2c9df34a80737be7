"""Embryo toolkit: novel, naturalistic 3-D objects and object categories for perception research.

The package tree is the architecture; data flows one way through it::

    Genotype --grow--> Embryo (Mesh + Genotype)                 morphogenesis/
    Mesh --check--> MeshReport                                  meshcheck.py
    Embryo/Mesh --evolve--> Lineage --> categories              phylogenesis/
    Categories --select--> members with a target distribution   phylogenesis/
    corresponding Meshes --morph / pca--> new Meshes            shapespace/
    Mesh --print--> STL at a size + printability report         fabrication/
    Mesh + Scene --render--> Rendering (RGBA image + mask)      rendering/

Subpackages and modules
-----------------------
mesh
    :class:`~toolkit.mesh.Mesh`, the triangle-mesh value object, and the icosahedron.
meshcheck
    Closed, manifold, winding, genus, slivers and self-intersections of a mesh.
morphogenesis
    Virtual morphogenesis: the genotype, morphogens, cell division, growth, movement,
    programmed cell death, mechanics, and the growth cycle that grows an embryo.
phylogenesis
    Virtual phylogenesis: lineages from any closed mesh, categories, feature distributions,
    category similarity against the true genealogy.
shapespace
    Morphing (schedules, regions, target distributions) and principal-component shape
    spaces between corresponding meshes; strips like the paper's Figures 5 and 6.
fabrication
    Haptic objects: binary STL at a physical size, volume-preserving smoothing, and a
    printability report after the float32 round trip.
rendering
    Trial images on moderngl: view, size in pixels or degrees, lights, textures, backgrounds,
    camouflage scenes, object masks.
params
    Frozen, validated parameter objects that round-trip through dicts (genotypes, scenes).
io
    Mesh files (OBJ, STL, PLY, OFF, GLB), provenance sidecars, atomic writes.
contactsheet
    Labelled grids of mesh pictures.
parallel, progress
    Worker processes (spawn) with a progress bar.
cli
    The ``embryo`` command, one module per subcommand.
errors
    :class:`~toolkit.errors.InputError` for everything a user can get wrong.

Heavy optional parts (moderngl, PsychoPy, Dask) are imported only where used, so
``import toolkit`` stays light.
"""

__version__ = "0.1.0"
