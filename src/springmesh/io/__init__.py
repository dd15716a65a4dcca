"""Reading and writing springmesh files, always atomically."""

from springmesh.io.atomic import (
    atomic_open,
    atomic_write_bytes,
    atomic_write_text,
    check_writable,
)
from springmesh.io.files import (
    SUFFIXES,
    export,
    from_dict,
    height_colors,
    load,
    load_template,
    read_text,
    save_template,
    surface_mesh,
    template_shape_error,
    to_dict,
    unity_to_zup,
)

__all__ = [
    "SUFFIXES",
    "atomic_open",
    "atomic_write_bytes",
    "atomic_write_text",
    "check_writable",
    "export",
    "from_dict",
    "height_colors",
    "load",
    "load_template",
    "read_text",
    "save_template",
    "surface_mesh",
    "template_shape_error",
    "to_dict",
    "unity_to_zup",
]
