"""Embryo toolkit: novel, naturalistic 3-D objects and object categories for perception research.

The package tree is the architecture; data flows one way through it::

    Genotype --grow--> Embryo (Mesh + Genotype)                 morphogenesis/
    Mesh --check--> MeshReport                                  meshcheck.py
    Embryo/Mesh --evolve--> Lineage --> categories              phylogenesis/
    Categories --select--> members with a target distribution   phylogenesis/
    corresponding Meshes --morph / pca--> new Meshes            shapespace/
    Mesh --print--> STL at a size + printability report         fabrication/
    Mesh + Scene --render--> Rendering (RGBA image + mask)      rendering/
    Recipe --build--> StimulusSet (manifest) --> assignments    stimset/
    StimulusSet + assignment --PsychoPy task--> data files      experiment/
    StimulusSet + config --jsPsych site, study server--> data   online/
    data + images --fragments/bayes--> p(F|C) --> report        inference/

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
stimset
    Stimulus sets: recipes, deterministic resumable builds on local workers or a Dask
    cluster, ``manifest.json`` with every file's sha256, counterbalanced assignments.
experiment
    The PsychoPy category-learning task: trial schedules, crash-safe data files with exact
    exposure logs, resume, the keyboard and simulated observers.
online
    The same session in a browser: ``embryo web`` (a jsPsych site) and ``embryo serve`` (the
    study server), writing the experiment's own data files.
inference
    Informative fragments (NCC, mutual information, greedy selection), exact per-subject
    p(F|C) and Bayes-rule predictions, comparison with behaviour, the HTML report; ``study``
    runs them over a study's files.
demo
    The main job end to end on the built-in demo (``embryo demo``, ``make run``).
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
