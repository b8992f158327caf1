"""Inria 3DGS PLY maps: read into an activated :class:`GaussianScene`, write back.

On disk (the layout of the Inria trainer, also read by most 3DGS viewers) one ``vertex`` element
holds per Gaussian::

    x y z nx ny nz f_dc_0..2 f_rest_0..(3*(K-1)-1) opacity scale_0..2 rot_0..3

with ``K = (d+1)^2`` SH coefficients per channel, ``f_rest`` stored channel-major
(``f_rest[c * (K-1) + k]`` is coefficient ``k+1`` of channel ``c``), ``scale`` as log of the
standard deviation, ``opacity`` as a logit and ``rot`` an unnormalised wxyz quaternion.
In memory scales are ``exp``-ed, opacities ``sigmoid``-ed and quaternions normalised.

Binary files are memory-mapped and converted with vectorised numpy, so a 1M-Gaussian binary map
loads in about a second; ascii files are parsed line by line by plyfile (use them for small maps).
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import plyfile
import torch

from ..types import GaussianScene
from .errors import FormatError

POSITION = ["x", "y", "z"]
NORMALS = ["nx", "ny", "nz"]
SH_DC = ["f_dc_0", "f_dc_1", "f_dc_2"]
SCALES = ["scale_0", "scale_1", "scale_2"]
ROTATION = ["rot_0", "rot_1", "rot_2", "rot_3"]
REQUIRED = POSITION + SH_DC + ["opacity"] + SCALES + ROTATION
# f_rest count -> SH degree
SH_DEGREE_OF_REST_COUNT = {0: 0, 9: 1, 24: 2, 45: 3}

_F_REST = re.compile(r"^f_rest_(\d+)$")


def _read_vertex_element(path: Path) -> plyfile.PlyElement:
    if not path.exists():
        raise FileNotFoundError(f"{path}: PLY file not found")
    if path.is_dir():
        raise FormatError(path, "is a directory, expected a PLY file")
    if path.stat().st_size == 0:
        raise FormatError(path, "empty file, expected a 3DGS PLY")
    try:
        with open(path, "rb") as f:
            # Binary bodies are memory-mapped (plyfile checks the size, so truncation fails here);
            # plyfile's non-mmap binary path loops in Python per vertex and is ~100x slower.
            data = plyfile.PlyData.read(f, mmap="c")
    except plyfile.PlyHeaderParseError as e:
        raise FormatError(path, f"not a valid PLY header ({e})") from e
    except plyfile.PlyElementParseError as e:
        raise FormatError(path, f"truncated or corrupt PLY body ({e})") from e
    except (plyfile.PlyParseError, ValueError, UnicodeDecodeError) as e:
        raise FormatError(path, f"cannot parse PLY ({e})") from e
    names = [el.name for el in data.elements]
    if "vertex" not in names:
        raise FormatError(path, f"no 'vertex' element (elements: {names or 'none'}); not a 3DGS PLY")
    return data["vertex"]


def _f_rest_names(path: Path, properties: list[str]) -> list[str]:
    indices = sorted(int(m.group(1)) for p in properties if (m := _F_REST.match(p)))
    if indices != list(range(len(indices))):
        raise FormatError(path, f"f_rest_* properties are not numbered 0..{len(indices) - 1}: got indices {indices}")
    if len(indices) not in SH_DEGREE_OF_REST_COUNT:
        raise FormatError(
            path, f"{len(indices)} f_rest_* properties; expected 0, 9, 24 or 45 (SH degree 0, 1, 2 or 3)"
        )
    return [f"f_rest_{i}" for i in indices]


def _columns(vertex: np.ndarray, names: list[str]) -> np.ndarray:
    """``[N, len(names)]`` float32 array of the named fields of a structured array."""
    out = np.empty((len(vertex), len(names)), dtype=np.float32)
    for i, name in enumerate(names):
        out[:, i] = vertex[name]
    return out


def _check_finite(path: Path, values: np.ndarray, names: list[str]) -> None:
    bad = ~np.isfinite(values)  # [N, P]
    if bad.any():
        rows, cols = np.nonzero(bad)
        bad_props = sorted({names[c] for c in cols})
        raise FormatError(
            path,
            f"{int(bad.sum())} non-finite (NaN/inf) values, first at Gaussian {int(rows[0])} "
            f"property '{names[cols[0]]}' (properties affected: {', '.join(bad_props)})",
        )


def read_ply(path: str | Path) -> GaussianScene:
    """Read an Inria 3DGS PLY (binary or ascii) into an activated float32 :class:`GaussianScene`.

    The SH degree (0..3) is inferred from the number of ``f_rest_*`` properties (0/9/24/45).

    Raises:
        FileNotFoundError: the file does not exist.
        FormatError: empty, truncated or non-PLY file, no ``vertex`` element, missing properties,
            a wrong ``f_rest`` count, NaN/inf values or zero quaternions (the message names the file).
    """
    path = Path(path)
    element = _read_vertex_element(path)
    properties = [p.name for p in element.properties]
    missing = [p for p in REQUIRED if p not in properties]
    if missing:
        raise FormatError(path, f"missing 3DGS properties in element 'vertex': {', '.join(missing)}")
    rest_names = _f_rest_names(path, properties)
    vertex = element.data
    if len(vertex) == 0:
        raise FormatError(path, "the 'vertex' element has 0 Gaussians")

    names = POSITION + SH_DC + rest_names + ["opacity"] + SCALES + ROTATION
    values = _columns(vertex, names)  # [N, P]
    _check_finite(path, values, names)

    n = len(vertex)
    num_rest = len(rest_names) // 3
    columns = torch.from_numpy(values)
    means = columns[:, 0:3]
    dc = columns[:, 3:6]  # [N, 3]
    rest = columns[:, 6 : 6 + 3 * num_rest].reshape(n, 3, num_rest).transpose(1, 2)  # [N, K-1, 3]
    o = 6 + 3 * num_rest
    opacity_logit = columns[:, o]
    log_scales = columns[:, o + 1 : o + 4]
    quats = columns[:, o + 4 : o + 8]

    quat_norm = quats.norm(dim=-1, keepdim=True)  # [N, 1]
    zero = quat_norm[:, 0] < 1e-12
    if bool(zero.any()):
        first = int(torch.nonzero(zero)[0, 0])
        raise FormatError(path, f"{int(zero.sum())} zero quaternions (rot_0..3 all 0), first at Gaussian {first}")

    return GaussianScene(
        means=means.contiguous(),
        quats=(quats / quat_norm).contiguous(),
        scales=torch.exp(log_scales).contiguous(),
        opacities=torch.sigmoid(opacity_logit).contiguous(),
        sh=torch.cat([dc[:, None, :], rest], dim=1).contiguous(),  # [N, K, 3]
    )


def write_ply(path: str | Path, scene: GaussianScene, binary: bool = True) -> None:
    """Write ``scene`` as an Inria 3DGS PLY (binary little-endian or ascii).

    Applies the inverse activations: ``log`` of the scales and ``logit`` of the opacities
    (clamped to (1e-7, 1 - 1e-7) and 1e-30 so that 0 and 1 stay finite). Normals are written as 0.
    """
    path = Path(path)
    n = len(scene)
    num_coeffs = scene.sh.shape[1]
    num_rest = num_coeffs - 1
    rest_names = [f"f_rest_{i}" for i in range(3 * num_rest)]
    names = POSITION + NORMALS + SH_DC + rest_names + ["opacity"] + SCALES + ROTATION

    sh = scene.sh.detach().cpu().double()
    opacities = scene.opacities.detach().cpu().double().clamp(1e-7, 1 - 1e-7)
    columns = torch.cat(
        [
            scene.means.detach().cpu().double(),
            torch.zeros(n, 3, dtype=torch.float64),
            sh[:, 0, :],
            sh[:, 1:, :].transpose(1, 2).reshape(n, 3 * num_rest),  # channel-major
            torch.logit(opacities)[:, None],
            scene.scales.detach().cpu().double().clamp_min(1e-30).log(),
            scene.quats.detach().cpu().double(),
        ],
        dim=1,
    ).numpy().astype(np.float32)  # [N, P]

    vertex = np.empty(n, dtype=[(name, "f4") for name in names])
    for i, name in enumerate(names):
        vertex[name] = columns[:, i]
    path.parent.mkdir(parents=True, exist_ok=True)
    element = plyfile.PlyElement.describe(vertex, "vertex")
    plyfile.PlyData([element], text=not binary, byte_order="<").write(str(path))


__all__ = ["read_ply", "write_ply", "SH_DEGREE_OF_REST_COUNT"]
