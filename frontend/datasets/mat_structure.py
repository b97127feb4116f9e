"""Structural check of MATLAB v5 ``.mat`` files before ``scipy.io.loadmat`` touches them.

scipy's compiled MAT-5 reader trusts the element tags: a corrupt file whose numeric data element
claims to be a nested matrix (``miMATRIX``) crashes the interpreter with a segmentation fault
(scipy 1.17, found by ``tests/test_parser_fuzz.py``). ``loadable_variables`` walks the element
structure in pure Python first — tags, sizes, compressed blocks, the array flags, dimensions and
name of every variable, and the data elements of numeric and sparse ones — and raises
``DataError`` for anything malformed. It returns the names of the 2-D numeric and sparse
variables, to pass to ``loadmat(variable_names=...)`` so that the bodies of other classes
(cells, structs, strings: never loop matrices) are skipped rather than parsed.

MAT-5 layout (MathWorks, "MAT-File Format", 2019): a 128-byte header ending in version ``0x0100``
and the endian mark ``IM`` / ``MI``, then top-level elements, each an 8-byte tag (type, byte
count; or the 4-byte "small element" form) and its data. Top-level elements are ``miMATRIX``
(14) or ``miCOMPRESSED`` (15, zlib holding one ``miMATRIX``). A matrix holds sub-elements padded
to 8 bytes: array flags (``miUINT32``, 8 bytes: class in the low byte, complex flag 0x800),
dimensions (``miINT32``), name (``miINT8``), then per class the real (and imaginary) data, or for
sparse matrices ``ir``, ``jc`` and the values.
"""

from __future__ import annotations

import math
import struct
import zlib
from pathlib import Path

import numpy as np

from loopgraph.frontend.errors import DataError

__all__ = ["loadable_variables"]

_HEADER = 128
_MI_INT8, _MI_INT32, _MI_UINT32, _MI_MATRIX, _MI_COMPRESSED = 1, 5, 6, 14, 15
# numeric element types: miINT8 .. miUINT32, miSINGLE, miDOUBLE, miINT64, miUINT64
_DTYPES = {1: "i1", 2: "u1", 3: "i2", 4: "u2", 5: "i4", 6: "u4", 7: "f4", 9: "f8", 12: "i8", 13: "u8"}
_NUMERIC_CLASSES = frozenset(range(6, 16))  # mxDOUBLE .. mxUINT64
_SPARSE_CLASS = 5
_COMPLEX = 0x800


class _Corrupt(Exception):
    """Internal: the structure is malformed (turned into ``DataError`` with the file name)."""


def _element(buf: bytes, pos: int, order: str, pad: bool) -> tuple[int, bytes, int]:
    """(type, data, position after it) of the element whose tag starts at ``pos``."""
    if pos + 8 > len(buf):
        raise _Corrupt(f"truncated element tag at byte {pos}")
    first, second = struct.unpack_from(order + "II", buf, pos)
    if first >> 16:  # small data element: type and size share the first word
        kind, size = first & 0xFFFF, first >> 16
        if size > 4:
            raise _Corrupt(f"small element of {size} bytes at byte {pos}")
        return kind, buf[pos + 4 : pos + 4 + size], pos + 8
    end = pos + 8 + second
    if end > len(buf):
        raise _Corrupt(f"element at byte {pos} claims {second} bytes past the end of its block")
    return first, buf[pos + 8 : end], pos + 8 + (-(-second // 8) * 8 if pad else second)


def _numbers(kind: int, data: bytes, order: str, what: str) -> np.ndarray:
    if kind not in _DTYPES:
        raise _Corrupt(f"{what}: element type {kind} is not numeric")
    dtype = np.dtype(_DTYPES[kind]).newbyteorder(order)
    if len(data) % dtype.itemsize:
        raise _Corrupt(f"{what}: {len(data)} bytes is not a whole number of {dtype.itemsize}-byte items")
    return np.frombuffer(data, dtype=dtype)


def _sparse(buf: bytes, pos: int, order: str, dims: list[int], complex_: bool) -> None:
    rows, cols = dims
    ir_kind, ir_data, pos = _element(buf, pos, order, True)
    jc_kind, jc_data, pos = _element(buf, pos, order, True)
    ir, jc = _numbers(ir_kind, ir_data, order, "sparse ir"), _numbers(jc_kind, jc_data, order, "sparse jc")
    parts = [_numbers(*_element(buf, pos, order, True)[:2], order, "sparse values")]
    if complex_:
        pos = _element(buf, pos, order, True)[2]
        parts.append(_numbers(*_element(buf, pos, order, True)[:2], order, "sparse imaginary values"))
    if len(jc) != cols + 1 or np.any(np.diff(jc.astype(np.int64)) < 0) or (len(jc) and jc[0] != 0):
        raise _Corrupt("sparse column pointers are not 0 .. nnz, non-decreasing, one per column + 1")
    nnz = int(jc[-1])
    if nnz > len(ir) or any(nnz > len(p) for p in parts) or np.any(ir[:nnz] >= rows) or np.any(ir[:nnz] < 0):
        raise _Corrupt("sparse row indices or values do not match the column pointers")


def _matrix(buf: bytes, order: str) -> tuple[str, int, list[int]]:
    """(name, class, dims) of one miMATRIX body, after checking its data elements."""
    if not buf:
        return "", 0, []  # an empty matrix
    kind, flags, pos = _element(buf, 0, order, True)
    if kind != _MI_UINT32 or len(flags) != 8:
        raise _Corrupt("array flags are not 8 bytes of miUINT32")
    word = struct.unpack_from(order + "I", flags)[0]
    mx_class, complex_ = word & 0xFF, bool(word & _COMPLEX)
    kind, dims_data, pos = _element(buf, pos, order, True)
    if kind != _MI_INT32 or len(dims_data) < 8 or len(dims_data) % 4:
        raise _Corrupt("dimensions are not two or more miINT32")
    dims = [int(d) for d in np.frombuffer(dims_data, dtype=np.dtype("i4").newbyteorder(order))]
    if min(dims) < 0:
        raise _Corrupt(f"negative dimension in {dims}")
    kind, name, pos = _element(buf, pos, order, True)
    if kind not in (_MI_INT8, 2):
        raise _Corrupt(f"array name has element type {kind}")
    if mx_class in _NUMERIC_CLASSES:
        for part in ("real", "imaginary")[: 1 + complex_]:
            kind, data, pos = _element(buf, pos, order, True)
            if len(_numbers(kind, data, order, f"{part} part")) != math.prod(dims):
                raise _Corrupt(f"{part} part does not hold {math.prod(dims)} values for dimensions {dims}")
    elif mx_class == _SPARSE_CLASS:
        if len(dims) != 2:
            raise _Corrupt(f"sparse matrix with dimensions {dims}")
        _sparse(buf, pos, order, dims, complex_)
    return name.decode("latin-1").rstrip("\x00"), mx_class, dims


def _variables(data: bytes, order: str) -> list[str]:
    names, pos = [], _HEADER
    while pos < len(data):
        kind, body, pos = _element(data, pos, order, False)
        if kind == _MI_COMPRESSED:
            try:
                body = zlib.decompressobj().decompress(body)
            except zlib.error as exc:
                raise _Corrupt(f"compressed variable does not inflate ({exc})") from None
            kind, body, _ = _element(body, 0, order, False)
        if kind != _MI_MATRIX:
            raise _Corrupt(f"top-level element of type {kind}, expected a matrix")
        name, mx_class, dims = _matrix(body, order)
        if len(dims) == 2 and (mx_class in _NUMERIC_CLASSES or mx_class == _SPARSE_CLASS):
            names.append(name)
    return names


def loadable_variables(path: str | Path, data: bytes) -> list[str] | None:
    """Names of the 2-D numeric and sparse variables of a MAT-5 file, after a structural check.

    Parameters
    ----------
    path : path-like
        Used in error messages.
    data : bytes
        The whole file.

    Returns
    -------
    list of str, or None
        None when ``data`` is not a MAT-5 file (v4, v7.3 / HDF5, or no MAT header at all): those
        are left to ``scipy.io.loadmat``, whose v4 reader is pure Python.

    Raises
    ------
    DataError
        The MAT-5 element structure is malformed (truncated, sizes that do not add up, a data
        element of the wrong type, a compressed block that does not inflate).
    """
    if len(data) < _HEADER or data[126:128] not in (b"IM", b"MI"):
        return None
    order = "<" if data[126:128] == b"IM" else ">"
    if struct.unpack_from(order + "H", data, 124)[0] != 0x0100:
        return None
    try:
        return _variables(data, order)
    except _Corrupt as exc:
        raise DataError(path, f"corrupt MATLAB .mat file: {exc}") from None
