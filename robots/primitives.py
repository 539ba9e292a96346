"""Provides URDF text for robots generated from primitives: boxes, capsules and hinges."""

from __future__ import annotations

from typing import Mapping


def _inertial(mass: float, ixx: float, iyy: float, izz: float, origin: str) -> str:
    return (f'<inertial>{origin}<mass value="{mass}"/>'
            f'<inertia ixx="{ixx:.6g}" iyy="{iyy:.6g}" izz="{izz:.6g}" ixy="0" ixz="0" iyz="0"/></inertial>')


def box_link(name: str, size: tuple[float, float, float], mass: float, xyz: str = "0 0 0") -> str:
    x, y, z = size
    origin = f'<origin xyz="{xyz}"/>'
    geometry = f'<geometry><box size="{x} {y} {z}"/></geometry>'
    inertia = _inertial(mass, mass * (y * y + z * z) / 12, mass * (x * x + z * z) / 12, mass * (x * x + y * y) / 12, origin)
    return f'<link name="{name}">{inertia}<visual>{origin}{geometry}</visual><collision>{origin}{geometry}</collision></link>'


def capsule_link(name: str, radius: float, length: float, mass: float, xyz: str, rpy: str = "0 0 0") -> str:
    """A capsule whose axis (its z) runs ``length`` between its cap centres, centred at ``xyz``
    and turned by ``rpy``; inertia as a solid cylinder of that length."""
    across = mass * (3 * radius * radius + length * length) / 12
    origin = f'<origin xyz="{xyz}" rpy="{rpy}"/>'
    geometry = f'<geometry><capsule radius="{radius}" length="{length}"/></geometry>'
    inertia = _inertial(mass, across, across, mass * radius * radius / 2, origin)
    return f'<link name="{name}">{inertia}<visual>{origin}{geometry}</visual><collision>{origin}{geometry}</collision></link>'


def hinge(name: str, parent: str, child: str, xyz: str, axis: str, limit: float, effort: float,
          fixed: Mapping[str, float]) -> str:
    """A revolute joint within +-limit rad about ``axis`` (see `hinge_range`)."""
    return hinge_range(name, parent, child, xyz, axis, -limit, limit, effort, fixed)


def sphere_link(name: str, radius: float, mass: float, xyz: str = "0 0 0") -> str:
    i = 2 * mass * radius * radius / 5
    origin = f'<origin xyz="{xyz}"/>'
    geometry = f'<geometry><sphere radius="{radius}"/></geometry>'
    return f'<link name="{name}">{_inertial(mass, i, i, i, origin)}<visual>{origin}{geometry}</visual><collision>{origin}{geometry}</collision></link>'


def hinge_range(name: str, parent: str, child: str, xyz: str, axis: str, lower: float, upper: float, effort: float,
                fixed: Mapping[str, float], velocity: float = 10.0) -> str:
    """A revolute joint from ``lower`` to ``upper`` rad about ``axis`` (rigid at its angle when
    ``fixed`` names it; the axis then must be a principal one)."""
    if name in fixed:
        rpy = " ".join(str(fixed[name] * float(a)) for a in axis.split())
        return (f'<joint name="{name}" type="fixed"><parent link="{parent}"/><child link="{child}"/>'
                f'<origin xyz="{xyz}" rpy="{rpy}"/></joint>')
    return (f'<joint name="{name}" type="revolute"><parent link="{parent}"/><child link="{child}"/>'
            f'<origin xyz="{xyz}"/><axis xyz="{axis}"/>'
            f'<limit lower="{lower}" upper="{upper}" effort="{effort}" velocity="{velocity:g}"/></joint>')
