"""Reading and writing files, with clear errors and never a half-written file."""

from toolkit.io.atomic import atomic_path, write_bytes, write_text
from toolkit.io.jsonfile import read_json
from toolkit.io.mesh import MESH_FORMATS, read_mesh, write_mesh
from toolkit.io.sidecar import sha256_of, sidecar_path, write_sidecar

__all__ = ["MESH_FORMATS", "atomic_path", "read_json", "read_mesh", "sha256_of",
           "sidecar_path", "write_bytes", "write_mesh", "write_sidecar", "write_text"]
