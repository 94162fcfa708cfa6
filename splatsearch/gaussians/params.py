"""The parameters of a 3D Gaussian Splatting map (paper section IV.A.1, Table I: c_i, mu_i, Sigma_i, o_i).

Each Gaussian G_i stores its mean mu_i (world, metres), a rotation as a quaternion [w, x, y, z]
(gsplat's order, not necessarily unit), log-scales (log metres, one per principal axis; Sigma_i =
R S S^T R^T), the logit of its opacity o_i and an RGB colour c_i in [0, 1] (no spherical harmonics:
the map is view-independent, as ActiveSplat's).
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import torch
from torch import Tensor

#: The names of the learnable tensors, in a fixed order (save/load and optimiser groups use it).
PARAM_NAMES = ("means", "quats", "log_scales", "logit_opacities", "colors")


@dataclass
class Gaussians:
    """A set of N Gaussians; a container that grows (:meth:`grow`) and prunes (:meth:`prune`) in place."""

    means: Tensor  # [N, 3] world, metres
    quats: Tensor  # [N, 4] [w, x, y, z], normalised where used
    log_scales: Tensor  # [N, 3] log metres
    logit_opacities: Tensor  # [N]
    colors: Tensor  # [N, 3] RGB in [0, 1]

    def __post_init__(self) -> None:
        n = self.means.shape[0]
        shapes = {"means": (n, 3), "quats": (n, 4), "log_scales": (n, 3), "logit_opacities": (n,), "colors": (n, 3)}
        for name, shape in shapes.items():
            t = getattr(self, name)
            if tuple(t.shape) != shape:
                raise ValueError(f"Gaussians.{name} has shape {tuple(t.shape)}, expected {shape}")

    def __len__(self) -> int:
        return self.means.shape[0]

    @property
    def scales(self) -> Tensor:  # [N, 3] metres
        return torch.exp(self.log_scales)

    @property
    def opacities(self) -> Tensor:  # [N] in (0, 1)
        return torch.sigmoid(self.logit_opacities)

    @property
    def device(self) -> torch.device:
        return self.means.device

    def tensors(self) -> dict[str, Tensor]:
        """The learnable tensors by name (:data:`PARAM_NAMES` order)."""
        return {name: getattr(self, name) for name in PARAM_NAMES}

    @classmethod
    def empty(cls, device: torch.device | str = "cpu") -> Gaussians:
        """No Gaussians (N = 0).

        Args:
            device: where the float32 tensors live.

        Returns:
            An empty container.
        """
        z = lambda *s: torch.zeros(*s, dtype=torch.float32, device=device)  # noqa: E731
        return cls(z(0, 3), z(0, 4), z(0, 3), z(0), z(0, 3))

    @classmethod
    def from_points(cls, points: Tensor, colors: Tensor, scales: Tensor, opacity: float) -> Gaussians:
        """Isotropic Gaussians at ``points`` [N, 3] with ``colors`` [N, 3] in [0, 1], ``scales`` [N] metres
        and one initial ``opacity`` in (0, 1).

        Args:
            points: [N, 3] float means, world metres.
            colors: [N, 3] float RGB in [0, 1].
            scales: [N] float standard deviation of each Gaussian (all three axes), metres.
            opacity: initial opacity of every Gaussian, in (0, 1).

        Returns:
            N float32 Gaussians on ``points``' device, with identity quaternions [1, 0, 0, 0].
        """
        if not 0.0 < opacity < 1.0:
            raise ValueError(f"initial opacity must lie in (0, 1), got {opacity}")
        n = points.shape[0]
        quats = torch.zeros(n, 4, dtype=torch.float32, device=points.device)
        quats[:, 0] = 1.0
        logit = torch.full((n,), float(torch.logit(torch.tensor(opacity))), dtype=torch.float32, device=points.device)
        return cls(points.float(), quats, torch.log(scales.float())[:, None].repeat(1, 3), logit, colors.float())

    def select(self, index: Tensor) -> Gaussians:
        """A new container holding the Gaussians at ``index`` (bool mask [N] or integer indices), detached.

        Args:
            index: [N] bool mask or [K] integer indices.

        Returns:
            The selected Gaussians, as detached copies.
        """
        return Gaussians(**{name: t.detach()[index].clone() for name, t in self.tensors().items()})

    def detach(self) -> Gaussians:
        return Gaussians(**{name: t.detach().clone() for name, t in self.tensors().items()})

    def to(self, device: torch.device | str) -> Gaussians:
        """A new container with the tensors moved to ``device`` (the same tensors if already there)."""
        return Gaussians(**{name: t.to(device) for name, t in self.tensors().items()})

    def requires_grad_(self, flag: bool = True) -> Gaussians:
        """Set ``requires_grad`` of every tensor to ``flag`` (bool), in place; returns this container."""
        for t in self.tensors().values():
            t.requires_grad_(flag)
        return self

    @torch.no_grad()
    def grow(self, other: Gaussians) -> None:
        """Append ``other``'s Gaussians (the tensors are replaced by new, detached leaves).

        Args:
            other: N' Gaussians on this container's device; N becomes N + N'.
        """
        for f in fields(self):
            setattr(self, f.name, torch.cat([getattr(self, f.name).detach(), getattr(other, f.name).detach()]))

    @torch.no_grad()
    def prune(self, keep: Tensor) -> None:
        """Keep only the Gaussians where the bool mask ``keep`` [N] is true.

        Args:
            keep: [N] bool mask (the tensors are replaced by detached copies).

        Raises:
            ValueError: ``keep`` is not a bool tensor of shape [N].
        """
        if keep.shape != (len(self),) or keep.dtype != torch.bool:
            raise ValueError(f"prune needs a bool mask of shape ({len(self)},), got {keep.dtype} {tuple(keep.shape)}")
        for f in fields(self):
            setattr(self, f.name, getattr(self, f.name).detach()[keep].clone())
