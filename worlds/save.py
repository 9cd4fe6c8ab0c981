"""A world as ROS map_server files (pure: the bytes; the CLI writes them).

The inverse of ``worlds.maps.load_world`` for a folder: low and tall bands as trinary PGM + yaml,
the start poses in ``starts.toml`` and the object list for the cameras.
"""

from __future__ import annotations

import json
from typing import Any

import numpy as np

from worlds.errors import WorldError
from worlds.maps import STARTS_NAME, BoolArray, Pose


def _pgm_bytes(solid: BoolArray) -> bytes:
    """A binary PGM of a solid mask in the shipped maps' values: 0 occupied, 254 free."""
    rows, cols = solid.shape
    pixels = np.where(solid, 0, 254).astype(np.uint8)
    return f"P5\n{cols} {rows}\n255\n".encode("ascii") + pixels.tobytes()


def _yaml_text(image: str, *, resolution_m: float, origin: tuple[float, float]) -> str:
    return (f"image: {image}\nmode: trinary\nresolution: {resolution_m:.6f}\n"
            f"origin: [{origin[0]:.6f}, {origin[1]:.6f}, 0.000000]\nnegate: 0\noccupied_thresh: 0.65\n"
            "free_thresh: 0.196\n")


def world_files(name: str, *, solid: BoolArray, tall_solid: BoolArray, resolution_m: float,
                origin: tuple[float, float] = (0.0, 0.0), starts: tuple[Pose, ...] = (),
                objects: tuple[dict[str, Any], ...] = (), note: str = "") -> dict[str, bytes]:
    """A world as the ROS map_server files that ``load_world(folder)`` reads back, by file name.

    Makes ``NAME.pgm``/``NAME.yaml`` (low band), ``NAME_tall.pgm``/``NAME_tall.yaml`` (tall band),
    ``starts.toml`` (one ``[NAME]`` entry) and ``NAME_objects.json`` (if ``objects``). Pixel values
    are 0 (solid) and 254 (free). The bytes depend only on the arguments.

    Args:
        name: Map name (file stem).
        solid: Low band, shape (rows, cols), row 0 at the top.
        tall_solid: Tall band, same shape.
        resolution_m: Cell size, metres.
        origin: World ``(x, y)`` of the image's lower-left corner, metres.
        starts: Start poses ``(x_m, y_m, yaw_rad)``.
        objects: Object list (``name``, ``kind``, ``in_band``, ``wall``, ``exact``, ``hull``).
        note: One line saying where the world comes from (written into starts.toml and the object list).

    Returns:
        File name -> content (write them into one folder).

    Raises:
        WorldError: the bands' shapes differ.
    """
    if solid.shape != tall_solid.shape:
        raise WorldError(f"tall band shape {tall_solid.shape} differs from {solid.shape}")
    files: dict[str, bytes] = {
        f"{name}.pgm": _pgm_bytes(np.asarray(solid, bool)),
        f"{name}.yaml": _yaml_text(f"{name}.pgm", resolution_m=resolution_m, origin=origin).encode(),
        f"{name}_tall.pgm": _pgm_bytes(np.asarray(tall_solid, bool) | np.asarray(solid, bool)),
        f"{name}_tall.yaml": _yaml_text(f"{name}_tall.pgm", resolution_m=resolution_m, origin=origin).encode(),
    }
    lines = ["# Five start poses, each at least 0.5 m from any obstacle, in the main free area, spread apart.",
             "# [x_m, y_m, yaw_rad] in the map frame."]
    if note:
        lines.append(f"# {note}")
    poses = ", ".join(f"[{x:.2f}, {y:.2f}, {yaw:.2f}]" for x, y, yaw in starts)
    lines += ["", f"[{name}]", f"starts = [{poses}]", ""]
    files[STARTS_NAME] = "\n".join(lines).encode()
    if objects:
        payload = {"source": note, "objects": list(objects)}
        files[f"{name}_objects.json"] = (json.dumps(payload, separators=(",", ":")) + "\n").encode()
    return files
