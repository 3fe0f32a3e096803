"""Tests for sphflow.io.vtk: the written XML is parsed back and every binary array decoded."""

from __future__ import annotations

import base64
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from sphflow.io.vtk import SnapshotSeries, write_vtu

_NUMPY = {"Float32": "<f4", "Float64": "<f8", "Int8": "<i1", "UInt8": "<u1", "Int16": "<i2",
          "UInt16": "<u2", "Int32": "<i4", "UInt32": "<u4", "Int64": "<i8", "UInt64": "<u8"}
_HEADER = {"UInt32": "<u4", "UInt64": "<u8"}


def decode(element: ET.Element, header_type: str) -> np.ndarray:
    """Decode one inline binary DataArray: base64 of (byte-count header + data)."""
    assert element.get("format") == "binary"
    raw = base64.b64decode(element.text.strip(), validate=True)
    header = np.dtype(_HEADER[header_type])
    nbytes = int(np.frombuffer(raw[: header.itemsize], dtype=header)[0])
    assert len(raw) == header.itemsize + nbytes, "byte count header does not match the data"
    values = np.frombuffer(raw[header.itemsize:], dtype=_NUMPY[element.get("type")])
    components = int(element.get("NumberOfComponents", "1"))
    return values.reshape(-1, components) if components > 1 else values


def read_vtu(path):
    root = ET.parse(path).getroot()
    assert root.get("type") == "UnstructuredGrid"
    assert root.get("byte_order") == "LittleEndian"
    header_type = root.get("header_type")
    piece = root.find("UnstructuredGrid/Piece")
    arrays = {el.get("Name"): decode(el, header_type) for el in piece.find("PointData")}
    points = decode(piece.find("Points/DataArray"), header_type)
    cells = {el.get("Name"): decode(el, header_type) for el in piece.find("Cells")}
    n = int(piece.get("NumberOfPoints"))
    assert int(piece.get("NumberOfCells")) == n
    return points, arrays, cells, n


def test_vtu_round_trip(tmp_path):
    rng = np.random.default_rng(3)
    n = 17
    points = rng.normal(size=(n, 3))
    data = {"density": rng.uniform(990, 1010, n), "velocity": rng.normal(size=(n, 3)),
            "kind": rng.integers(0, 3, n).astype(np.int32), "speed32": rng.random(n).astype(np.float32),
            "wall": rng.random(n) > 0.5}
    data["density"][4] = np.nan
    path = write_vtu(tmp_path / "snap" / "p.vtu", points, data)
    assert path.exists()
    got_points, arrays, cells, count = read_vtu(path)
    assert count == n
    assert got_points.dtype == np.float64 and np.array_equal(got_points, points)
    assert set(arrays) == set(data)
    assert np.array_equal(arrays["density"], data["density"], equal_nan=True)
    assert np.array_equal(arrays["velocity"], data["velocity"])
    assert arrays["kind"].dtype == np.dtype("<i4") and np.array_equal(arrays["kind"], data["kind"])
    assert arrays["speed32"].dtype == np.dtype("<f4") and np.array_equal(arrays["speed32"], data["speed32"])
    assert np.array_equal(arrays["wall"], data["wall"].astype(np.uint8))
    assert np.array_equal(cells["connectivity"], np.arange(n))
    assert np.array_equal(cells["offsets"], np.arange(1, n + 1))
    assert np.array_equal(cells["types"], np.ones(n))  # VTK_VERTEX
    assert not [p for p in path.parent.iterdir() if p.name.endswith(".tmp")]


def test_big_endian_input_is_written_little_endian(tmp_path):
    points = np.arange(6, dtype=">f8").reshape(2, 3)
    values = np.array([1.5, -2.5], dtype=">f8")
    got_points, arrays, _, _ = read_vtu(write_vtu(tmp_path / "be.vtu", points, {"v": values}))
    assert np.array_equal(got_points, points) and np.array_equal(arrays["v"], values)


def test_empty_snapshot(tmp_path):
    got_points, arrays, cells, n = read_vtu(write_vtu(tmp_path / "e.vtu", np.zeros((0, 3)), {"rho": np.zeros(0)}))
    assert n == 0 and got_points.size == 0 and arrays["rho"].size == 0 and cells["types"].size == 0


@pytest.mark.parametrize("points, data, words", [
    (np.zeros((4, 2)), {}, ["points", "(4, 2)"]),
    (np.zeros((4, 3)), {"rho": np.zeros(3)}, ["rho", "(3,)", "(4,)"]),
    (np.zeros((4, 3)), {"c": np.zeros(4, dtype=complex)}, ["complex"]),
])
def test_bad_input_raises_before_writing(tmp_path, points, data, words):
    with pytest.raises(ValueError) as info:
        write_vtu(tmp_path / "bad.vtu", points, data)
    for word in words:
        assert word in str(info.value)
    assert list(tmp_path.iterdir()) == []


def read_pvd(path):
    root = ET.parse(path).getroot()
    assert root.get("type") == "Collection"
    return [(float(ds.get("timestep")), ds.get("file")) for ds in root.find("Collection")]


def test_snapshot_series_keeps_pvd_up_to_date(tmp_path):
    series = SnapshotSeries(tmp_path / "vtk", "particles")
    times = [0.0, 0.1, 0.30000000000000004]
    for i, t in enumerate(times):
        n = 3 + i
        path = series.add(t, np.full((n, 3), float(i)), {"id": np.arange(n)})
        assert path.name == f"particles_{i:05d}.vtu"
        listed = read_pvd(tmp_path / "vtk" / "particles.pvd")
        assert listed == [(times[k], f"particles_{k:05d}.vtu") for k in range(i + 1)]
    assert len(series) == 3
    for (t, path), expected in zip(series.entries, times):
        assert t == expected
        points, arrays, _, n = read_vtu(path)
        assert np.array_equal(arrays["id"], np.arange(n))
    assert not [p for p in (tmp_path / "vtk").iterdir() if p.name.endswith(".tmp")]


def test_snapshot_times_must_increase(tmp_path):
    series = SnapshotSeries(tmp_path, "p")
    series.add(0.5, np.zeros((1, 3)))
    with pytest.raises(ValueError, match="increase"):
        series.add(0.5, np.zeros((1, 3)))
    with pytest.raises(ValueError, match="finite"):
        series.add(float("nan"), np.zeros((1, 3)))
    assert read_pvd(tmp_path / "p.pvd") == [(0.5, "p_00000.vtu")]
    with pytest.raises(ValueError, match="stem"):
        SnapshotSeries(tmp_path, "sub/p")
