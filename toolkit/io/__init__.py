"""Reading and writing files, with clear errors and never a half-written file."""

from toolkit.io.atomic import atomic_path, is_part, remove_parts, write_bytes, write_text
from toolkit.io.jsonfile import read_json
from toolkit.io.mesh import MESH_FORMATS, read_mesh, write_mesh
from toolkit.io.sidecar import sha256_of, sidecar_path, write_sidecar
from toolkit.io.staging import folder_out, refuse_overwriting, staged

__all__ = ["MESH_FORMATS", "atomic_path", "folder_out", "is_part", "read_json", "read_mesh",
           "refuse_overwriting", "remove_parts", "sha256_of", "sidecar_path", "staged",
           "write_bytes", "write_mesh", "write_sidecar", "write_text"]
