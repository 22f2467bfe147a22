"""Pole regions of a design (Chilali & Gahinet 1996): `HalfPlane`, `Disk`, `Sector`, and
how a design reads its options into them."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..params import check_real
from .plants import check_positive


@dataclass(frozen=True)
class HalfPlane:
    """The region Re(z) < max_real of the s-plane (Chilali & Gahinet 1996): decay rate
    -max_real. Continuous time only."""

    max_real: float

    def __post_init__(self):
        object.__setattr__(self, "max_real", check_real("HalfPlane max_real", self.max_real))

    discrete = False

    def lmi(self, p, acp, tighten=0.0):
        """M(P, A_c P) < 0 of the region, shrunk by `tighten` (the half-plane moved left)."""
        return acp + acp.T - 2 * (self.max_real - tighten) * p

    def contains(self, poles):
        return np.real(poles) < self.max_real


@dataclass(frozen=True)
class Disk:
    """The disk ``|z - center| < radius``, center real (Chilali & Gahinet 1996): in the s-plane
    it bounds the poles' speed, and so the gain and the bandwidth; in the z-plane (with
    ``dt``) Disk(0, r) is a decay rate -ln(r) / dt."""

    center: float
    radius: float

    def __post_init__(self):
        object.__setattr__(self, "center", check_real("Disk center", self.center))
        object.__setattr__(self, "radius", check_real("Disk radius", self.radius))
        if not self.radius > 0:
            raise ValueError(f"Disk radius must be positive, got {self.radius!r}")

    discrete = True

    def lmi(self, p, acp, tighten=0.0):
        radius = self.radius - tighten
        return ((-radius * p) & (acp - self.center * p)) // (
            (acp.T - self.center * p) & (-radius * p))

    def contains(self, poles):
        return np.abs(poles - self.center) < self.radius


@dataclass(frozen=True)
class Sector:
    """The conic sector ``|Im z| < -Re z tan(theta)``, cos(theta) = min_damping, of the s-plane:
    every pole has damping ratio at least min_damping (Chilali & Gahinet 1996).
    Continuous time only."""

    min_damping: float

    def __post_init__(self):
        value = check_real("Sector min_damping", self.min_damping)
        if not 0 < value < 1:
            raise ValueError(f"Sector min_damping must be in (0, 1), got {self.min_damping!r}")
        object.__setattr__(self, "min_damping", value)

    discrete = False

    def lmi(self, p, acp, tighten=0.0):
        # tightened: the sector's apex moved left to -tighten, inside the sector itself
        acp = acp + tighten * p
        theta = np.arccos(self.min_damping)
        s, c = np.sin(theta), np.cos(theta)
        return ((s * (acp + acp.T)) & (c * (acp - acp.T))) // (
            (c * (acp.T - acp)) & (s * (acp + acp.T)))

    def contains(self, poles):
        tan = np.tan(np.arccos(self.min_damping))
        return -np.real(poles) * tan > np.abs(np.imag(poles))


def design_regions(decay, region, dt=None):
    """The regions of a design: the stability region itself first (Re z < 0, or ``|z| < 1``
    with `dt`), then the decay rate, then the user's."""
    regions = [HalfPlane(0.0) if dt is None else Disk(0.0, 1.0)]
    if decay is not None:
        decay = check_positive("decay", decay, allow_zero=True)
        regions.append(HalfPlane(-decay) if dt is None else Disk(0.0, float(np.exp(-decay * dt))))
    if region is not None:
        items = region if isinstance(region, (list, tuple)) else [region]
        for item in items:
            if not isinstance(item, (HalfPlane, Disk, Sector)):
                raise ValueError(f"region must be HalfPlane, Disk, Sector or a list of "
                                 f"them, got {item!r}")
            if dt is not None and not item.discrete:
                raise ValueError(f"region {item!r} is an s-plane region; with dt the "
                                 "regions are z-plane disks (Disk(center, radius))")
            regions.append(item)
    return regions


def region_speed(region):
    """How far from the origin a region reaches (1/time unit), for scaling time."""
    if isinstance(region, HalfPlane):
        return abs(region.max_real)
    if isinstance(region, Disk):
        return abs(region.center) + region.radius
    return 0.0


def scaled_region(region, omega0):
    """The region in time scaled by omega0 (s -> s / omega0)."""
    if omega0 == 1.0 or isinstance(region, Sector):
        return region
    if isinstance(region, HalfPlane):
        return HalfPlane(region.max_real / omega0)
    return Disk(region.center / omega0, region.radius / omega0)


def describe_region(region, dt):
    if dt is None and isinstance(region, HalfPlane) and region.max_real == 0:
        return "(38)"
    if dt is not None and isinstance(region, Disk) and (region.center, region.radius) == (0, 1):
        return "(38) discrete"
    return repr(region)
