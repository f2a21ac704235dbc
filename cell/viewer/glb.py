"""A GLB encoder for one vertex-coloured, unlit triangle mesh whose geometry is packed once."""

from __future__ import annotations

import json
import struct

import numpy as np

from models.errors import ConfigError

_FLOAT, _USHORT, _UINT, _UBYTE = 5126, 5123, 5125, 5121
_ARRAY, _ELEMENTS = 34962, 34963


class ColouredMeshGlb:
    """Packs positions and faces once; ``encode`` appends a colour buffer to them.

    The GLB holds one primitive with POSITION, indices (uint16 below 65536 vertices, else
    uint32) and COLOR_0 (RGBA unsigned bytes, normalised, linear), and a double-sided unlit
    material (KHR_materials_unlit), so the surface shows exactly the colours of the colour
    bar, unshaded, and needs no normals. The colour buffer is the file's last bytes, so a
    recolour is one concatenation.

    Args:
        vertices: Vertex positions in the node frame [m], (V, 3).
        faces: Triangle vertex indices, (F, 3).
    """

    def __init__(self, vertices, faces) -> None:
        v = np.ascontiguousarray(vertices, dtype=np.float32)
        f = np.asarray(faces)
        if v.ndim != 2 or v.shape[1] != 3 or f.ndim != 2 or f.shape[1] != 3:
            raise ConfigError(f"expected vertices (V, 3) and faces (F, 3); got {v.shape}, {f.shape}")
        small = len(v) < 65536
        f = np.ascontiguousarray(f, dtype=np.uint16 if small else np.uint32)
        self.n_vertices = len(v)
        index_bytes = f.tobytes() + b"\0" * (-f.nbytes % 4)
        parts = [v.tobytes(), index_bytes]
        views, offset = [], 0
        for data, target in zip(parts, (_ARRAY, _ELEMENTS)):
            views.append({"buffer": 0, "byteOffset": offset, "byteLength": len(data), "target": target})
            offset += len(data)
        views[1]["byteLength"] = f.nbytes
        views.append({"buffer": 0, "byteOffset": offset, "byteLength": 4 * len(v), "target": _ARRAY})
        bin_len = offset + 4 * len(v)
        primitive = {"attributes": {"POSITION": 0, "COLOR_0": 2}, "indices": 1, "material": 0, "mode": 4}
        doc = {
            "asset": {"version": "2.0", "generator": "grindcell.viewer"},
            "scene": 0,
            "scenes": [{"nodes": [0]}],
            "nodes": [{"mesh": 0}],
            "meshes": [{"primitives": [primitive]}],
            "materials": [
                {
                    "pbrMetallicRoughness": {"baseColorFactor": [1, 1, 1, 1], "metallicFactor": 0.0},
                    "doubleSided": True,
                    "extensions": {"KHR_materials_unlit": {}},
                }
            ],
            "extensionsUsed": ["KHR_materials_unlit"],
            "buffers": [{"byteLength": bin_len}],
            "bufferViews": views,
            "accessors": [
                {
                    "bufferView": 0,
                    "componentType": _FLOAT,
                    "count": len(v),
                    "type": "VEC3",
                    "min": v.min(axis=0).tolist(),
                    "max": v.max(axis=0).tolist(),
                },
                {"bufferView": 1, "componentType": _USHORT if small else _UINT, "count": f.size, "type": "SCALAR"},
                {"bufferView": 2, "componentType": _UBYTE, "count": len(v), "type": "VEC4", "normalized": True},
            ],
        }
        js = json.dumps(doc, separators=(",", ":")).encode()
        js += b" " * (-len(js) % 4)
        total = 12 + 8 + len(js) + 8 + bin_len
        self._prefix = b"".join(
            [
                struct.pack("<4sII", b"glTF", 2, total),
                struct.pack("<II", len(js), 0x4E4F534A),
                js,
                struct.pack("<II", bin_len, 0x004E4942),
                *parts,
            ]
        )

    def encode(self, linear_rgba) -> bytearray:
        """The GLB with these vertex colours.

        A fresh ``bytearray`` (not ``bytes``): viser compares a newly assigned property with
        the stored one only when the stored one is hashable, and hashing 5 MB of GLB took
        about 8 ms of every 100k-vertex push; msgpack sends a bytearray as the same binary.

        Args:
            linear_rgba: Linear RGBA bytes per vertex, uint8 (V, 4) (DeviationLut.linear_rgba).

        Returns:
            The GLB file's bytes.
        """
        c = np.ascontiguousarray(linear_rgba, dtype=np.uint8)
        if c.shape != (self.n_vertices, 4):
            raise ConfigError(f"expected colours of shape ({self.n_vertices}, 4); got {c.shape}")
        return bytearray().join([self._prefix, memoryview(c).cast("B")])
