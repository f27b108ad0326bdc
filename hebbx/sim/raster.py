"""Light maps from arrays: reading, checking and hashing the file of a raster world.

A raster is a 2-D array of light values in 0..255: row i is read at y, column j at x, by the
authors' index rule (hebbx.sim.maps.raster_at). One file gives one array, whatever its format:

- ``.npy``: the array (numbers only, no pickles);
- ``.mat``: MATLAB's variable ``I``, as fudavd/EC_swarm's ``utils/Gradient Maps/*.mat`` name
  it (MATLAB v5/v7 files: scipy reads them; v7.3 files are HDF5, which it does not);
- ``.png``: a grayscale image, 8 bits (0..255 as stored) or 16 bits (scaled to 0..255). Its
  first row is row 0, the row at y = 0, so an image viewer shows the arena upside down.

A world knows its array by the SHA-256 of the file's bytes (``light_sha256``): that is what a
job's id holds, so a moved file keeps its jobs and an edited one makes new ones. Every
problem with a file is a RasterError, one line naming the file.
"""

from __future__ import annotations

import hashlib
import io
from pathlib import Path

import numpy as np

SUFFIXES = (".mat", ".npy", ".png")
MAT_VARIABLE = "I"  # the authors' name for the array in their .mat files
# What the kernel gets for a formula map (never read): read-only like every array read,
# so that both kinds of map run one compiled kernel (numba types read-only arrays apart).
NO_RASTER = np.zeros((1, 1))
NO_RASTER.setflags(write=False)


class RasterError(ValueError):
    """A light-map file that cannot be used: ``path: problem``, one line."""


def read(path: str | Path) -> tuple[np.ndarray, str]:
    """(the checked array as C-contiguous float64, the SHA-256 of the file's bytes).

    The bytes are read and hashed on every call (a light map is a few hundred kB), and the
    array parsed from them once per content in a process: an evolution asks every
    generation, and a file rewritten in place, whatever its size and time stamp, is seen."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in SUFFIXES:
        raise RasterError(f"{path}: not a light map file (known: {', '.join(SUFFIXES)})")
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise RasterError(f"{path}: {_why(exc)}") from None
    digest = hashlib.sha256(data).hexdigest()
    key = (suffix, digest)
    if key not in _PARSED:
        # parsed from the bytes that were hashed, so the hash is that of the array used
        array = checked(_PARSERS[suffix](str(path), io.BytesIO(data)), str(path))
        array.setflags(write=False)  # shared by every caller of the cache
        if len(_PARSED) >= _PARSED_MAX:
            _PARSED.pop(next(iter(_PARSED)))
        _PARSED[key] = array
    return _PARSED[key], digest


_PARSED: dict[tuple[str, str], np.ndarray] = {}  # (suffix, SHA-256) -> array, oldest first
_PARSED_MAX = 16


def _short(exc: Exception) -> str:
    """A library's message on one line (scipy's and numpy's may run over several)."""
    return " ".join(str(exc).split())


def _why(exc: OSError) -> str:
    if isinstance(exc, FileNotFoundError):
        return "no such file"
    return (exc.strerror or str(exc)).lower()


def _npy(path: str, stream: io.BytesIO) -> np.ndarray:
    try:
        return np.load(stream, allow_pickle=False)
    except ValueError as exc:
        if "allow_pickle" in str(exc):
            raise RasterError(f"{path}: holds Python objects, not numbers") from None
        raise RasterError(f"{path}: not a .npy array ({_short(exc)})") from None
    except (OSError, EOFError) as exc:
        raise RasterError(f"{path}: not a .npy array ({_short(exc)})") from None


def _mat(path: str, stream: io.BytesIO) -> np.ndarray:
    from scipy.io import loadmat

    try:
        variables = loadmat(stream)
    except NotImplementedError:  # scipy's answer to v7.3 files
        raise RasterError(
            f"{path}: a MATLAB v7.3 (HDF5) file, which scipy cannot read: save it with "
            "save(..., '-v7') in MATLAB, or as .npy"
        ) from None
    except Exception as exc:  # scipy raises ValueError, TypeError, ... on damaged files
        raise RasterError(f"{path}: not a MATLAB .mat file ({_short(exc)})") from None
    if MAT_VARIABLE not in variables:
        have = sorted(k for k in variables if not k.startswith("__"))
        raise RasterError(
            f"{path}: no variable {MAT_VARIABLE!r} (has: {', '.join(have) or 'none'})"
        )
    return variables[MAT_VARIABLE]


def _png(path: str, stream: io.BytesIO) -> np.ndarray:
    # Pillow (matplotlib's own PNG reader) gives the stored integers; matplotlib's imread
    # would give floats in 0..1 that no longer say which integer a pixel held.
    from PIL import Image, UnidentifiedImageError

    try:
        image = Image.open(stream, formats=["PNG"])
        image.load()
    except (UnidentifiedImageError, OSError, SyntaxError) as exc:
        raise RasterError(f"{path}: not a PNG image ({_short(exc)})") from None
    if image.mode == "L":
        return np.asarray(image)
    if image.mode.startswith("I;16"):
        return np.asarray(image).astype(np.float64) * (255.0 / 65535.0)
    raise RasterError(f"{path}: not a grayscale image (mode {image.mode}); give 8 or 16 bit gray")


_PARSERS = {".npy": _npy, ".mat": _mat, ".png": _png}


def checked(array, path: str) -> np.ndarray:
    """``array`` as a light map (C-contiguous float64), or a RasterError saying why not."""
    array = np.asarray(array)
    if array.dtype.kind not in "biuf":
        raise RasterError(f"{path}: holds {array.dtype} values, not real numbers")
    if array.ndim != 2:
        shape = " x ".join(map(str, array.shape)) or "a single value"
        raise RasterError(f"{path}: a {array.ndim}-D array ({shape}); a light map is 2-D")
    if array.size == 0:
        raise RasterError(f"{path}: an empty array ({array.shape[0]} x {array.shape[1]})")
    array = np.ascontiguousarray(array, dtype=np.float64)
    bad = int(np.count_nonzero(~np.isfinite(array)))
    if bad:
        raise RasterError(f"{path}: {bad} values are NaN or infinite")
    low, high = float(array.min()), float(array.max())
    if low < 0.0 or high > 255.0:
        raise RasterError(f"{path}: values outside 0..255 (from {low:g} to {high:g})")
    return array


def cells_per_metre(shape: tuple[int, int], arena_size: float, light_cell: float | None) -> float:
    """The index rule's scale: 1 / light_cell, or columns / arena_size (the authors' 750
    cells over 30 m: 25 per metre), which needs a square array to cover a square arena."""
    if light_cell is not None:
        return 1.0 / light_cell
    rows, cols = shape
    if rows != cols:
        raise ValueError(
            f"is {rows} x {cols} (rows x columns): a map that is not square needs light_cell"
        )
    return cols / arena_size


def lookup(cfg) -> tuple[np.ndarray, float]:
    """(array, cells per metre) that the kernel reads for a WorldConfig; a formula map's
    placeholder otherwise. The file must still hold the content the world names."""
    if cfg.light_map != "raster":
        return NO_RASTER, 0.0
    if cfg.light_file is None:
        raise RasterError(
            f"light_file: the world names its map only by SHA-256 {cfg.light_sha256}; "
            "give the file (a job's sources say where it was)"
        )
    array, sha = read(cfg.light_file)
    if cfg.light_sha256 is not None and sha != cfg.light_sha256:
        raise RasterError(
            f"{cfg.light_file}: SHA-256 {sha[:12]}..., not the world's {cfg.light_sha256[:12]}... "
            "(the file changed)"
        )
    try:
        return array, cells_per_metre(array.shape, cfg.arena_size, cfg.light_cell)
    except ValueError as exc:
        raise RasterError(f"{cfg.light_file}: {exc}") from None
