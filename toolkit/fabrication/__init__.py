"""Fabrication: getting a mesh ready for a 3-D printer (Hauffen et al. 2012, Protocol 5).

"'Print-out' 3-D objects using a 3-D prototyper. If necessary, adjust the object's size and
smooth the object's surface prior to printing." The paper's objects were about 6 cm wide.

Modules
-------
size
    :func:`~toolkit.fabrication.size.scale_to`: the object's size in millimetres. Binary STL
    itself is read and written by :mod:`toolkit.io.stl`.
smoothing
    :func:`~toolkit.fabrication.smoothing.taubin` lambda|mu smoothing and
    :func:`~toolkit.fabrication.smoothing.smooth`, which also keeps the enclosed volume.
printability
    :func:`~toolkit.fabrication.printability.report`: watertight, wound, positive volume,
    self-intersections and thinnest wall of the mesh as binary STL stores it.
"""
