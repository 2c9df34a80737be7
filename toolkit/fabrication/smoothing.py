"""Surface smoothing before printing: Taubin lambda|mu smoothing, optionally volume-keeping.

Plain Laplacian smoothing moves every vertex towards the mean of its neighbours and shrinks the
object; Taubin (1995) alternates a shrinking step (``lam > 0``) with an inflating one
(``mu < -lam``), a low-pass filter that removes bumps while keeping the overall size. Both use
uniform ("umbrella") weights here. Faces are never changed, so smoothed meshes correspond to
their originals vertex for vertex.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from toolkit.errors import InputError
from toolkit.mesh import Mesh


def umbrella(mesh: Mesh) -> sp.csr_matrix:
    """(n, n) uniform Laplacian ``W - I``, where ``W`` averages each vertex's neighbours.

    Vertices no face uses have no neighbours and get a zero row (they do not move).
    """
    n = len(mesh.vertices)
    e = mesh.edges
    rows = np.concatenate([e[:, 0], e[:, 1]])
    cols = np.concatenate([e[:, 1], e[:, 0]])
    adjacency = sp.csr_matrix((np.ones(len(rows)), (rows, cols)), shape=(n, n))
    degree = np.asarray(adjacency.sum(axis=1)).ravel()
    inv = np.divide(1.0, degree, out=np.zeros(n), where=degree > 0)
    return (sp.diags(inv) @ adjacency - sp.diags((degree > 0).astype(float))).tocsr()


def taubin(mesh: Mesh, iterations: int = 10, lam: float = 0.5, mu: float = -0.53) -> Mesh:
    """Taubin lambda|mu smoothing with uniform weights.

    Each iteration is one step ``v += lam * L v`` followed by one step ``v += mu * L v``.
    ``mu = 0`` gives plain Laplacian smoothing (``iterations`` steps of ``lam``).

    Parameters
    ----------
    mesh : Mesh
    iterations : int
        Number of lambda|mu pairs (>= 0).
    lam : float
        Shrinking factor, in (0, 1].
    mu : float
        Inflating factor, in [-1, 0]; Taubin's filter needs ``mu < -lam``.

    Returns
    -------
    Mesh
        Same faces, smoothed vertices.
    """
    if int(iterations) != iterations or iterations < 0:
        raise InputError(f"smoothing iterations {iterations}; expected an integer >= 0")
    if not 0.0 < lam <= 1.0:
        raise InputError(f"Taubin lambda {lam}; expected a number in (0, 1]")
    if not -1.0 <= mu <= 0.0:
        raise InputError(f"Taubin mu {mu}; expected a number in [-1, 0]")
    lap = umbrella(mesh)
    v = np.array(mesh.vertices)
    for _ in range(int(iterations)):
        v += lam * (lap @ v)
        if mu:
            v += mu * (lap @ v)
    return mesh.with_vertices(v)


def smooth(mesh: Mesh, iterations: int = 10, preserve_volume: bool = True) -> Mesh:
    """Taubin-smooth ``mesh`` and, by default, restore its enclosed volume.

    With ``preserve_volume`` the smoothed mesh is scaled uniformly about its vertex centroid
    so that its enclosed volume equals the original's; Taubin smoothing alone still shrinks a
    little, and a printed object should keep its size.

    Parameters
    ----------
    mesh : Mesh
    iterations : int
        Taubin iterations (``lam=0.5, mu=-0.53``).
    preserve_volume : bool
        Rescale to the original volume afterwards.

    Raises
    ------
    InputError
        ``preserve_volume`` on a mesh whose volume (before or after) is not positive: an open
        or inward-wound mesh has no volume to keep.
    """
    out = taubin(mesh, iterations)
    if not preserve_volume or iterations == 0:
        return out
    before, after = mesh.volume, out.volume
    if before <= 0 or after <= 0:
        raise InputError(f"cannot keep the volume while smoothing: enclosed volume is "
                         f"{before:.6g} before and {after:.6g} after; expected a closed, "
                         "outward-wound mesh")
    centre = out.vertices.mean(axis=0)
    factor = (before / after) ** (1.0 / 3.0)
    return out.with_vertices(centre + (out.vertices - centre) * factor)
