"""Goal pictures that carry their truth: where a picture was rendered, in the PNG itself.

``cogmap sim camera`` writes the pose it rendered from (world frame), the world and the camera
(``front`` or ``panorama``) into a PNG ``tEXt`` chunk (keyword ``cogmap:truth``, JSON text);
``cogmap reach`` and ``cogmap bench reach`` read it back to judge an image goal from the truth.
An agent service never sees it: the mission carries the pixels only.

OpenCV writes no text chunks, so this module inserts one after the ``IHDR`` chunk of the bytes
``cv2.imencode`` makes, and reads chunks back with a small parser (the PNG chunk layout: 4-byte
big-endian length, 4-byte type, data, CRC-32 of type and data). Pure apart from ``read_truth``
and ``write_picture``, which touch one file each.
"""

from __future__ import annotations

import json
import struct
import zlib
from dataclasses import asdict, dataclass
from pathlib import Path

import cv2
import numpy as np
import numpy.typing as npt

from runtime.files import write_atomic
from schemas.errors import ConfigError

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
TRUTH_KEYWORD = "cogmap:truth"


@dataclass(frozen=True, slots=True)
class PictureTruth:
    """Where a goal picture was taken.

    Attributes:
        world: World name (or map path) the simulator rendered.
        x_m: Camera rig position x, world frame, metres.
        y_m: Position y, metres.
        yaw_rad: Robot heading, world frame, radians.
        camera: ``"front"`` (one camera image) or ``"panorama"`` (the rig side by side).
    """

    world: str
    x_m: float
    y_m: float
    yaw_rad: float
    camera: str = "front"

    @property
    def xy(self) -> tuple[float, float]:
        """The position, world frame."""
        return self.x_m, self.y_m


def _chunk(kind: bytes, data: bytes) -> bytes:
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)


def chunks(png: bytes) -> list[tuple[bytes, bytes]]:
    """The ``(type, data)`` chunks of a PNG file's bytes, in order.

    Raises:
        ValueError: not a PNG, a truncated chunk or a bad CRC.
    """
    if not png.startswith(PNG_SIGNATURE):
        raise ValueError("not a PNG file")
    out = []
    at = len(PNG_SIGNATURE)
    while at < len(png):
        if at + 8 > len(png):
            raise ValueError("truncated PNG chunk header")
        (length,) = struct.unpack(">I", png[at:at + 4])
        kind = png[at + 4:at + 8]
        end = at + 8 + length
        if end + 4 > len(png):
            raise ValueError(f"truncated PNG chunk {kind!r}")
        data = png[at + 8:end]
        (crc,) = struct.unpack(">I", png[end:end + 4])
        if crc != zlib.crc32(kind + data) & 0xFFFFFFFF:
            raise ValueError(f"bad CRC in PNG chunk {kind!r}")
        out.append((kind, data))
        at = end + 4
        if kind == b"IEND":
            break
    return out


def with_text(png: bytes, keyword: str, text: str) -> bytes:
    """``png`` with a ``tEXt`` chunk ``keyword``/``text`` right after its ``IHDR`` (Latin-1 text).

    Raises:
        ValueError: not a PNG whose first chunk is ``IHDR``, or a keyword PNG does not allow.
    """
    if not 1 <= len(keyword) <= 79 or "\0" in keyword:
        raise ValueError(f"bad PNG text keyword {keyword!r}")
    parsed = chunks(png)
    if not parsed or parsed[0][0] != b"IHDR":
        raise ValueError("PNG does not start with IHDR")
    head = len(PNG_SIGNATURE) + 12 + len(parsed[0][1])
    text_chunk = _chunk(b"tEXt", keyword.encode("latin-1") + b"\0" + text.encode("latin-1"))
    return png[:head] + text_chunk + png[head:]


def texts(png: bytes) -> dict[str, str]:
    """The ``tEXt`` chunks of a PNG as keyword -> text."""
    out = {}
    for kind, data in chunks(png):
        if kind == b"tEXt" and b"\0" in data:
            keyword, _, text = data.partition(b"\0")
            out[keyword.decode("latin-1")] = text.decode("latin-1")
    return out


def encode_picture(image: npt.NDArray[np.uint8], truth: PictureTruth | None) -> bytes:
    """A PNG of ``image`` (BGR or grey uint8) with ``truth`` in a ``tEXt`` chunk (none if None).

    Examples:
        >>> import numpy as np
        >>> png = encode_picture(np.zeros((4, 6, 3), np.uint8), PictureTruth("w", 1.0, -2.0, 0.5, "front"))
        >>> truth_of(png)
        PictureTruth(world='w', x_m=1.0, y_m=-2.0, yaw_rad=0.5, camera='front')
    """
    ok, encoded = cv2.imencode(".png", image)
    if not ok:
        raise ValueError(f"OpenCV could not encode an image of shape {image.shape} as PNG")
    png = encoded.tobytes()
    if truth is None:
        return png
    return with_text(png, TRUTH_KEYWORD, json.dumps(asdict(truth), sort_keys=True))


def truth_of(png: bytes) -> PictureTruth | None:
    """The truth a PNG carries, None when it has none (or it is not a PNG, or the text is malformed)."""
    try:
        text = texts(png).get(TRUTH_KEYWORD)
    except ValueError:
        return None
    if text is None:
        return None
    try:
        data = json.loads(text)
        return PictureTruth(world=str(data["world"]), x_m=float(data["x_m"]), y_m=float(data["y_m"]),
                            yaw_rad=float(data["yaw_rad"]), camera=str(data.get("camera", "front")))
    except (ValueError, KeyError, TypeError):
        return None


def write_picture(path: Path, image: npt.NDArray[np.uint8], truth: PictureTruth | None) -> None:
    """Write a goal picture PNG (atomically) with its truth.

    Raises:
        OSError: the file cannot be written.
    """
    path.parent.mkdir(parents=True, exist_ok=True)
    write_atomic(path, encode_picture(image, truth))


def read_truth(path: Path) -> PictureTruth | None:
    """The truth of a goal picture file, None without one.

    Raises:
        ConfigError: the file cannot be read.
    """
    try:
        return truth_of(path.read_bytes())
    except OSError as exc:
        raise ConfigError(f"cannot read {path}: {exc}") from exc
