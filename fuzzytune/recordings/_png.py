"""PNG frame I/O for recordings (the only module of the package that imports Pillow).

Pillow rather than cv2: it reports truncated and non-PNG files as exceptions (cv2 returns
``None``), it keeps 16-bit grayscale, and the recording format should not depend on the
vision stack. Frames are written to a temporary name and renamed, so a reader never sees a
half-written PNG under its final name.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
from PIL import Image

from fuzzytune.errors import DatasetError

__all__ = ["PIXEL_FORMATS", "read_png", "write_png"]

#: pixel format name -> (numpy dtype, channels, Pillow mode)
PIXEL_FORMATS: dict[str, tuple[np.dtype, int, str]] = {
    "gray8": (np.dtype(np.uint8), 1, "L"),
    "gray16": (np.dtype(np.uint16), 1, "I;16"),
    "rgb8": (np.dtype(np.uint8), 3, "RGB"),
}


def check_array(img: np.ndarray, pixel_format: str, shape_hw: tuple[int, int], where: str) -> None:
    """Raise :class:`DatasetError` unless ``img`` is a frame of the declared format and size.

    Parameters
    ----------
    img : ndarray, shape (h, w) or (h, w, 3)
        The frame.
    pixel_format : str
        One of :data:`PIXEL_FORMATS`.
    shape_hw : tuple of int
        Expected ``(height_px, width_px)``.
    where : str
        Prefix of the error message (file and row).
    """
    dtype, channels, _ = PIXEL_FORMATS[pixel_format]
    expected = shape_hw if channels == 1 else (*shape_hw, channels)
    if not isinstance(img, np.ndarray):
        raise DatasetError(f"{where}: expected a numpy array frame, got {type(img).__name__}")
    if img.dtype != dtype:
        raise DatasetError(
            f"{where}: frame dtype {img.dtype} does not match pixel_format {pixel_format!r} "
            f"(expected {dtype})"
        )
    if img.shape != expected:
        raise DatasetError(
            f"{where}: frame is {_shape_text(img.shape)} but the metadata declares "
            f"{_shape_text(expected)} (height x width[x channels])"
        )


def _shape_text(shape: tuple[int, ...]) -> str:
    return "x".join(str(s) for s in shape)


def write_png(
    path: Path, img: np.ndarray, pixel_format: str, *, compress_level: int = 6, fsync: bool = False
) -> None:
    """Write ``img`` as a PNG at ``path`` atomically (temporary file, then rename).

    Parameters
    ----------
    path : Path
        Final file name.
    img : ndarray, shape (h, w) or (h, w, 3)
        Frame already checked with :func:`check_array`.
    pixel_format : str
        One of :data:`PIXEL_FORMATS`.
    compress_level : int
        zlib level 0-9.
    fsync : bool
        Force the bytes to disk before the rename.
    """
    _, _, mode = PIXEL_FORMATS[pixel_format]
    arr = np.ascontiguousarray(img)
    if mode == "I;16":
        image = Image.frombuffer("I;16", (arr.shape[1], arr.shape[0]), arr.astype("<u2").tobytes())
    else:
        image = Image.fromarray(arr)  # uint8 (h, w) -> "L", uint8 (h, w, 3) -> "RGB"
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "wb") as fh:
        image.save(fh, format="PNG", compress_level=compress_level)
        fh.flush()
        if fsync:
            os.fsync(fh.fileno())
    os.replace(tmp, path)


def read_png(path: Path, pixel_format: str, shape_hw: tuple[int, int], where: str) -> np.ndarray:
    """Read one frame and check it against the metadata.

    Parameters
    ----------
    path : Path
        The PNG file.
    pixel_format : str
        Declared pixel format (one of :data:`PIXEL_FORMATS`).
    shape_hw : tuple of int
        Declared ``(height_px, width_px)`` of the stored frame.
    where : str
        Prefix of error messages (file and row).

    Returns
    -------
    ndarray, shape (h, w) or (h, w, 3)
        Read-only array of the declared dtype.
    """
    dtype, channels, _ = PIXEL_FORMATS[pixel_format]
    try:
        with Image.open(path) as image:
            if image.format != "PNG":
                raise DatasetError(f"{where}: frame {path.name} is not a PNG file ({image.format})")
            image.load()
            mode = image.mode
            if channels == 1 and dtype == np.uint16:
                if mode not in ("I;16", "I;16B", "I", "L"):
                    raise DatasetError(
                        f"{where}: frame {path.name} has mode {mode}, expected 16-bit grayscale"
                    )
                arr = np.asarray(image).astype(np.uint16)
            elif channels == 1:
                if mode != "L":
                    raise DatasetError(
                        f"{where}: frame {path.name} has mode {mode}, expected 8-bit grayscale (L)"
                    )
                arr = np.asarray(image)
            else:
                if mode != "RGB":
                    raise DatasetError(
                        f"{where}: frame {path.name} has mode {mode}, expected RGB (rgb8)"
                    )
                arr = np.asarray(image)
    except FileNotFoundError:
        raise DatasetError(f"{where}: frame file {path} is missing") from None
    except DatasetError:
        raise
    except (OSError, ValueError, SyntaxError) as err:
        raise DatasetError(f"{where}: frame {path.name} is unreadable ({err})") from None
    arr = np.array(arr, dtype=dtype, copy=True)
    check_array(arr, pixel_format, shape_hw, f"{where}: frame {path.name}")
    arr.setflags(write=False)
    return arr
