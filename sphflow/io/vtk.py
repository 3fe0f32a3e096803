"""Particle snapshots for ParaView: VTK XML UnstructuredGrid (.vtu) files and a .pvd series.

Snapshots are for looking at a run (where the wave climbs, where particles leak), not for
analysis, which reads the netCDF run file. The format is chosen so ParaView opens it with
no plugin and no extra dependency here: one vertex cell per particle, arrays inline as
base64 binary (a UInt64 byte-count header followed by the little-endian data, encoded as
one block, which is how VTK's own reader decodes uncompressed inline data).

Every file is written atomically (temporary file + rename), so ParaView watching the folder
never sees half a snapshot, and the .pvd is rewritten after each snapshot so a run that
dies still leaves a series that opens.
"""

from __future__ import annotations

import base64
import math
import os
from pathlib import Path
from typing import Mapping
from xml.sax.saxutils import quoteattr

import numpy as np

from sphflow.io.runfile import atomic_write

#: Type of the byte-count header before each binary array (matches the ``header_type`` attribute).
HEADER_TYPE = "UInt64"
_HEADER_DTYPE = np.dtype("<u8")
#: VTK cell type of a single point.
VTK_VERTEX = 1

_VTK_TYPES = {
    np.dtype(np.float32): "Float32", np.dtype(np.float64): "Float64",
    np.dtype(np.int8): "Int8", np.dtype(np.uint8): "UInt8",
    np.dtype(np.int16): "Int16", np.dtype(np.uint16): "UInt16",
    np.dtype(np.int32): "Int32", np.dtype(np.uint32): "UInt32",
    np.dtype(np.int64): "Int64", np.dtype(np.uint64): "UInt64",
}


def vtk_type_name(dtype) -> str:
    """VTK name of a numpy dtype; booleans travel as UInt8 (VTK has no bit arrays in XML binary)."""
    dtype = np.dtype(dtype)
    if dtype == np.bool_:
        return "UInt8"
    try:
        return _VTK_TYPES[dtype.newbyteorder("=")]
    except KeyError:
        raise ValueError(f"dtype {dtype} has no VTK equivalent; use a float or integer array") from None


def encode_binary(array: np.ndarray) -> str:
    """Base64 of (UInt64 byte count + little-endian data), as one block."""
    arr = np.asarray(array)
    if arr.dtype == np.bool_:
        arr = arr.astype(np.uint8)
    data = np.ascontiguousarray(arr, dtype=arr.dtype.newbyteorder("<")).tobytes()
    header = np.array([len(data)], dtype=_HEADER_DTYPE).tobytes()
    return base64.b64encode(header + data).decode("ascii")


def _data_array(array: np.ndarray, name: str | None, components: int) -> str:
    attrs = f'type="{vtk_type_name(array.dtype)}"'
    if name is not None:
        attrs += f" Name={quoteattr(name)}"
    attrs += f' NumberOfComponents="{components}" format="binary"'
    return f"<DataArray {attrs}>{encode_binary(array)}</DataArray>"


def _check_points(points) -> np.ndarray:
    pts = np.asarray(points, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise ValueError(f"points has shape {pts.shape}; expected (n, 3) (pad 2-D positions with a zero "
                         "coordinate in the plane they lie in)")
    return pts


def _check_point_data(point_data: Mapping[str, np.ndarray], n: int) -> dict[str, np.ndarray]:
    out = {}
    for name, values in point_data.items():
        if not isinstance(name, str) or not name:
            raise ValueError(f"point_data name {name!r}: expected a non-empty string")
        arr = np.asarray(values)
        if arr.ndim not in (1, 2) or arr.shape[0] != n or (arr.ndim == 2 and arr.shape[1] < 1):
            raise ValueError(f"point_data[{name!r}] has shape {arr.shape}; expected ({n},) or ({n}, k), "
                             f"one row per point")
        vtk_type_name(arr.dtype)  # fail here, before anything is written
        out[name] = arr
    return out


def vtu_text(points, point_data: Mapping[str, np.ndarray] | None = None) -> str:
    """The .vtu document for ``points`` (n, 3) and per-point arrays (n,) or (n, k)."""
    pts = _check_points(points)
    n = pts.shape[0]
    arrays = _check_point_data(point_data or {}, n)
    lines = [
        '<?xml version="1.0"?>',
        f'<VTKFile type="UnstructuredGrid" version="1.0" byte_order="LittleEndian" header_type="{HEADER_TYPE}">',
        "  <UnstructuredGrid>",
        f'    <Piece NumberOfPoints="{n}" NumberOfCells="{n}">',
        "      <PointData>",
    ]
    for name, arr in arrays.items():
        components = 1 if arr.ndim == 1 else arr.shape[1]
        lines.append("        " + _data_array(arr, name, components))
    lines += [
        "      </PointData>",
        "      <Points>",
        "        " + _data_array(pts, "Points", 3),
        "      </Points>",
        "      <Cells>",
        "        " + _data_array(np.arange(n, dtype=np.int64), "connectivity", 1),
        "        " + _data_array(np.arange(1, n + 1, dtype=np.int64), "offsets", 1),
        "        " + _data_array(np.full(n, VTK_VERTEX, dtype=np.uint8), "types", 1),
        "      </Cells>",
        "    </Piece>",
        "  </UnstructuredGrid>",
        "</VTKFile>",
        "",
    ]
    return "\n".join(lines)


def _write_text(path: Path, text: str) -> Path:
    def write(tmp: Path) -> None:
        with open(tmp, "w", encoding="utf-8", newline="\n") as handle:
            handle.write(text)
    return atomic_write(path, write)


def write_vtu(path: str | os.PathLike, points, point_data: Mapping[str, np.ndarray] | None = None) -> Path:
    """Write one particle snapshot (vertex cells, inline base64 binary) atomically; returns the path."""
    return _write_text(Path(path), vtu_text(points, point_data))


def pvd_text(entries: list[tuple[float, str]]) -> str:
    """A ParaView Collection listing (time, relative file name) pairs."""
    lines = ['<?xml version="1.0"?>',
             '<VTKFile type="Collection" version="0.1" byte_order="LittleEndian">',
             "  <Collection>"]
    for time, filename in entries:
        lines.append(f'    <DataSet timestep="{time!r}" group="" part="0" file={quoteattr(filename)}/>')
    lines += ["  </Collection>", "</VTKFile>", ""]
    return "\n".join(lines)


class SnapshotSeries:
    """Snapshots ``name_00000.vtu``, ``name_00001.vtu``, ... in ``folder``, indexed by ``name.pvd``.

    The series starts empty: the first :meth:`add` rewrites ``name.pvd`` with that snapshot
    only (a rerun replaces the old series rather than appending to it). File names in the
    .pvd are relative, so the folder can be moved or copied as a whole.
    """

    def __init__(self, folder: str | os.PathLike, name: str):
        if not name or any(sep in name for sep in ("/", "\\")) or name.startswith("."):
            raise ValueError(f"SnapshotSeries name {name!r}: expected a plain file stem "
                             "(no path separator, not starting with '.')")
        self.folder = Path(folder)
        self.name = name
        self._entries: list[tuple[float, str]] = []

    @property
    def pvd_path(self) -> Path:
        return self.folder / f"{self.name}.pvd"

    @property
    def entries(self) -> list[tuple[float, Path]]:
        """(time [s], path) of every snapshot written so far, in order."""
        return [(time, self.folder / filename) for time, filename in self._entries]

    def __len__(self) -> int:
        return len(self._entries)

    def add(self, time: float, points, point_data: Mapping[str, np.ndarray] | None = None) -> Path:
        """Write the next snapshot at simulated ``time`` [s] and update the .pvd; returns the .vtu path.

        Times must increase: ParaView orders the series by them.
        """
        t = float(time)
        if not math.isfinite(t):
            raise ValueError(f"snapshot time {time!r} is not finite")
        if self._entries and t <= self._entries[-1][0]:
            raise ValueError(f"snapshot time {t!r} s does not follow the previous one "
                             f"({self._entries[-1][0]!r} s); times must increase")
        filename = f"{self.name}_{len(self._entries):05d}.vtu"
        path = write_vtu(self.folder / filename, points, point_data)
        self._entries.append((t, filename))
        _write_text(self.pvd_path, pvd_text(self._entries))
        return path


__all__ = [
    "HEADER_TYPE",
    "VTK_VERTEX",
    "vtk_type_name",
    "encode_binary",
    "vtu_text",
    "write_vtu",
    "pvd_text",
    "SnapshotSeries",
]
