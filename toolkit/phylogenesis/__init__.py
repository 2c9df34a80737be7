"""Virtual phylogenesis: lineages, categories, feature distributions and similarity.

Modules
-------
lineage
    Recipes, specimens and lineages; :func:`~toolkit.phylogenesis.lineage.evolve` grows a
    family tree from an ancestor (icosahedron, embryo or any closed mesh); lineage files.
mutation
    How a child's genotype differs from its parent's.
repair
    Checking, and safely repairing, meshes that found a lineage.
familytree
    The family-tree figure (the paper's Figure 3).
features
    Measured shape features: size by volume and by extent, elongation, area, compactness,
    curvature statistics.
selection
    Target distributions and choosing members to match them; bimodality statistics.
distribution
    Choosing category members to reach a target, growing more candidates when short.
similarity
    Shape distances (Procrustes, D2 descriptors), hierarchical clustering, category merge
    heights, tree distances, cophenetic correlation, dendrograms.
compare
    Category similarity of a lineage, checked against its genealogy.
"""
