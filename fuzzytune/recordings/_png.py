"""PNG frame I/O for recordings (the only module of the package that imports Pillow).

Pillow rather than cv2: it reports truncated and non-PNG files as exceptions (cv2 returns
``None``), it keeps 16-bit grayscale, and the recording format should not depend on the
vision stack. Frames are written to a unique temporary name (``fuzzytune._files``: O_EXCL,
never a fixed ``*.tmp`` that a planted symlink could redirect) and renamed, so a reader never
sees a half-written PNG under its final name.

Reading checks the file (regular, at most :data:`MAX_PNG_BYTES`) and then the size the PNG
header declares against the size the metadata declares *before* decoding any pixel, so a
header claiming 40000 x 40000 px (a decompression bomb) costs nothing.
"""

from __future__ import annotations

import io
import warnings
from pathlib import Path

import numpy as np
from PIL import Image

from fuzzytune import _files
from fuzzytune.errors import DatasetError

__all__ = ["PIXEL_FORMATS", "MAX_PNG_BYTES", "read_png", "write_png"]

#: Largest frame file read (bytes): a 16-bit 8K frame stored raw is ~66 MB.
MAX_PNG_BYTES = 256 * 1024 * 1024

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
    buf = io.BytesIO()
    image.save(buf, format="PNG", compress_level=compress_level)
    _files.atomic_write(path, buf.getvalue(), what="frame", fsync=fsync, error=DatasetError)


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
    if not path.exists() and not path.is_symlink():
        raise DatasetError(f"{where}: frame file {path} is missing")
    try:
        data = _files.read_bytes(path, what="frame", max_bytes=MAX_PNG_BYTES, error=DatasetError)
    except DatasetError as err:  # a device, FIFO, folder or oversized file: say which row
        raise DatasetError(f"{where}: {err}") from None
    height, width = shape_hw
    try:
        with warnings.catch_warnings():
            # The declared size is checked below before decoding; Pillow's own bomb check
            # (a warning, or an error at twice its limit) must not print or escape.
            warnings.simplefilter("ignore", Image.DecompressionBombWarning)
            image_cm = Image.open(io.BytesIO(data), formats=["PNG"])
        with image_cm as image:
            if image.format != "PNG":
                raise DatasetError(f"{where}: frame {path.name} is not a PNG file ({image.format})")
            if image.size != (width, height):
                w_px, h_px = image.size
                raise DatasetError(
                    f"{where}: frame {path.name}: frame is {h_px}x{w_px} but the metadata "
                    f"declares {height}x{width} (height x width, from the PNG header; not decoded)"
                )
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
    except Image.DecompressionBombError:
        raise DatasetError(
            f"{where}: frame {path.name}: its PNG header declares an image far larger than the "
            f"metadata's {height}x{width} px (decompression bomb?); not decoded"
        ) from None
    except (OSError, ValueError, SyntaxError, EOFError) as err:
        raise DatasetError(f"{where}: frame {path.name} is unreadable ({err})") from None
    arr = np.array(arr, dtype=dtype, copy=True)
    check_array(arr, pixel_format, shape_hw, f"{where}: frame {path.name}")
    arr.setflags(write=False)
    return arr
