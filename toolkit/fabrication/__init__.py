"""Fabrication: getting a mesh ready for a 3-D printer (Hauffen et al. 2012, Protocol 5).

"'Print-out' 3-D objects using a 3-D prototyper. If necessary, adjust the object's size and
smooth the object's surface prior to printing." The paper's objects were about 6 cm wide.

Modules
-------
stl
    :func:`~toolkit.fabrication.stl.scale_to` (size in millimetres) and a binary STL writer
    and reader of our own (deterministic bytes, atomic writes, exact vertex merging).
smoothing
    :func:`~toolkit.fabrication.smoothing.taubin` lambda|mu smoothing and
    :func:`~toolkit.fabrication.smoothing.smooth`, which also keeps the enclosed volume.
printability
    :func:`~toolkit.fabrication.printability.report`: watertight, wound, positive volume,
    self-intersections and thinnest wall of the mesh as binary STL stores it.
"""
