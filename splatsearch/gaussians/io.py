"""Saving and loading Gaussians: safetensors (lossless, with metadata) and .ply in the Inria 3DGS layout.

The .ply has the vertex properties of Kerbl et al.'s reference code, which common viewers (SuperSplat,
the SIBR viewer, antimatter15/splat) open: x y z, nx ny nz (zeros), f_dc_0..2 (degree-0 spherical
harmonics, colour = 0.5 + SH_C0 * f_dc), opacity (logit), scale_0..2 (log), rot_0..3 (w x y z).
Files are written to a temporary name and renamed, so a reader never sees a half-written file.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import torch
from safetensors.torch import load_file, safe_open, save_file

from ..atomic import atomic_write
from .params import PARAM_NAMES, Gaussians

SH_C0 = 0.28209479177387814  #: degree-0 spherical-harmonic constant
PLY_PROPERTIES = ("x", "y", "z", "nx", "ny", "nz", "f_dc_0", "f_dc_1", "f_dc_2", "opacity",
                  "scale_0", "scale_1", "scale_2", "rot_0", "rot_1", "rot_2", "rot_3")


def save_safetensors(path: str | os.PathLike, gaussians: Gaussians, metadata: dict[str, str] | None = None) -> Path:
    """Save the Gaussians losslessly (float32, CPU) to a .safetensors file, written atomically.

    Args:
        path: the file to write (parent folders are made).
        gaussians: N Gaussians; their :data:`~splatsearch.gaussians.params.PARAM_NAMES` tensors are saved.
        metadata: str -> str entries stored in the file's header (default: none).

    Returns:
        The path written.
    """
    tensors = {k: v.detach().float().contiguous().cpu() for k, v in gaussians.tensors().items()}
    return atomic_write(path, lambda p: save_file(tensors, str(p), metadata=metadata or {}))


def load_safetensors(path: str | os.PathLike) -> tuple[Gaussians, dict[str, str]]:
    """Load Gaussians written by :func:`save_safetensors`.

    Args:
        path: a .safetensors file holding every tensor of :data:`~splatsearch.gaussians.params.PARAM_NAMES`.

    Returns:
        The Gaussians (CPU tensors as stored) and the file's metadata (empty if none).

    Raises:
        FileNotFoundError: no file at ``path``.
        ValueError: a tensor is missing.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no Gaussian map at {path}")
    tensors = load_file(str(path))
    missing = set(PARAM_NAMES) - set(tensors)
    if missing:
        raise ValueError(f"{path} is not a Gaussian map: missing tensors {sorted(missing)}")
    with safe_open(str(path), "pt") as f:
        metadata = f.metadata() or {}
    return Gaussians(**{k: tensors[k] for k in PARAM_NAMES}), metadata


def save_ply(path: str | os.PathLike, gaussians: Gaussians) -> Path:
    """Save the Gaussians as a binary little-endian .ply in the Inria 3DGS layout (see the module docstring).

    Args:
        path: the file to write, atomically (parent folders are made).
        gaussians: N Gaussians, written as float32.

    Returns:
        The path written.
    """
    g = {k: v.detach().float().cpu().numpy() for k, v in gaussians.tensors().items()}
    n = len(gaussians)
    data = np.concatenate([g["means"], np.zeros((n, 3), np.float32), (g["colors"] - 0.5) / SH_C0,
                           g["logit_opacities"][:, None], g["log_scales"], g["quats"]], axis=1).astype("<f4")
    header = "ply\nformat binary_little_endian 1.0\n" + f"element vertex {n}\n"
    header += "".join(f"property float {p}\n" for p in PLY_PROPERTIES) + "end_header\n"

    def write(p: Path) -> None:
        with open(p, "wb") as f:
            f.write(header.encode("ascii"))
            f.write(data.tobytes())

    return atomic_write(path, write)


def load_ply(path: str | os.PathLike) -> Gaussians:
    """Read a .ply written by :func:`save_ply` or by the Inria code (higher SH bands are ignored).

    Args:
        path: a binary little-endian .ply with float vertex properties, at least those of the Inria layout.

    Returns:
        The N Gaussians as float32 CPU tensors (colour = 0.5 + SH_C0 * f_dc).

    Raises:
        FileNotFoundError: no file at ``path``.
        ValueError: not a .ply of that layout.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no .ply at {path}")
    raw = path.read_bytes()
    end = raw.find(b"end_header\n")
    if not raw.startswith(b"ply\n") or end < 0:
        raise ValueError(f"{path} is not a .ply file")
    lines = raw[:end].decode("ascii").splitlines()
    if "format binary_little_endian 1.0" not in lines:
        raise ValueError(f"{path}: only binary little-endian .ply is supported")
    n = next(int(line.split()[2]) for line in lines if line.startswith("element vertex"))
    props = [line.split()[2] for line in lines if line.startswith("property float")]
    if len(props) != sum(line.startswith("property") for line in lines) or not set(PLY_PROPERTIES[6:]) <= set(props):
        raise ValueError(f"{path}: expected float properties {PLY_PROPERTIES} (Inria 3DGS layout), got {props}")
    arr = np.frombuffer(raw, dtype="<f4", count=n * len(props), offset=end + len("end_header\n")).reshape(n, len(props))
    col = {p: arr[:, i] for i, p in enumerate(props)}
    stack = lambda names: torch.from_numpy(np.stack([col[c] for c in names], 1).copy())  # noqa: E731
    return Gaussians(stack(["x", "y", "z"]), stack([f"rot_{i}" for i in range(4)]),
                     stack([f"scale_{i}" for i in range(3)]), torch.from_numpy(col["opacity"].copy()),
                     stack([f"f_dc_{i}" for i in range(3)]) * SH_C0 + 0.5)
