"""Shape variation: morphing and principal-component shape spaces.

Modules
-------
morph
    Morphs between corresponding meshes: schedules, regional weights, target distributions.
pca
    Principal-component shape spaces: the average object, components, new objects, strips,
    grids and random samples; saved and loaded.
figures
    Strips of shapes (the paper's Figures 5 and 6).
"""
