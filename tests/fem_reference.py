"""An independent finite-element model of the arm at rest, for cross-checking the
assumed-modes frequencies.

Planar Euler-Bernoulli frame elements (axial rod + bending beam, consistent mass), with the
hubs, elbow drive and payload lumped at their nodes. Nothing here comes from tlfmctl but
the parameter set: it shares no code with `tlfmctl.modes` or `tlfmctl.model`.
"""

import numpy as np
from scipy.linalg import eigh


def _element(length, density, rigidity, axial):
    L = length
    k = np.zeros((6, 6))
    m = np.zeros((6, 6))
    ax = [0, 3]
    k[np.ix_(ax, ax)] = axial / L * np.array([[1, -1], [-1, 1]])
    m[np.ix_(ax, ax)] = density * L / 6 * np.array([[2, 1], [1, 2]])
    bd = [1, 2, 4, 5]
    k[np.ix_(bd, bd)] = rigidity / L**3 * np.array(
        [[12, 6 * L, -12, 6 * L], [6 * L, 4 * L**2, -6 * L, 2 * L**2],
         [-12, -6 * L, 12, -6 * L], [6 * L, 2 * L**2, -6 * L, 4 * L**2]])
    m[np.ix_(bd, bd)] = density * L / 420 * np.array(
        [[156, 22 * L, 54, -13 * L], [22 * L, 4 * L**2, 13 * L, -3 * L**2],
         [54, 13 * L, 156, -22 * L], [-13 * L, -3 * L**2, -22 * L, 4 * L**2]])
    return k, m


def _rotation(angle):
    c, s = np.cos(angle), np.sin(angle)
    r = np.array([[c, s, 0], [-s, c, 0], [0, 0, 1]])
    t = np.zeros((6, 6))
    t[:3, :3] = r
    t[3:, 3:] = r
    return t


def arm_frequencies(params, theta2, joints, elements=24, axial_rigidity=None):
    """Flexible natural frequencies (rad/s, ascending) of the arm at rest, by FEM.

    joints="clamped": both joint angles held (link 2 welded to the tip of link 1);
    joints="free": hinges with the hub inertias only, the two zero modes removed.
    axial_rigidity defaults to the steel strips' E A (inextensible for all purposes).
    """
    p = params
    if axial_rigidity is None:
        # Any EA >> EI / l^2 makes the links inextensible, as the assumed-modes model
        # assumes; 1e6 EI / l^2 keeps the axial modes far above the bending ones.
        axial_rigidity = tuple(1e6 * ei / l**2 for ei, l in zip(p.flexural_rigidity,
                                                               p.link_length))
    # Degrees of freedom: node-wise (ux, uy, rot); the base translations are fixed.
    count = 0

    def new():
        nonlocal count
        count += 1
        return count - 1

    link_nodes = []
    for i in range(2):
        nodes = []
        for j in range(elements + 1):
            if i == 0 and j == 0:
                nodes.append([None, None, new() if joints == "free" else None])
            elif i == 1 and j == 0:
                tip1 = link_nodes[0][-1]
                rot = new() if joints == "free" else tip1[2]
                nodes.append([tip1[0], tip1[1], rot])
            else:
                nodes.append([new(), new(), new()])
        link_nodes.append(nodes)
    K = np.zeros((count, count))
    M = np.zeros((count, count))
    angles = (0.0, theta2)
    for i in range(2):
        le = p.link_length[i] / elements
        k, m = _element(le, p.link_density[i], p.flexural_rigidity[i], axial_rigidity[i])
        t = _rotation(angles[i])
        k, m = t.T @ k @ t, t.T @ m @ t
        for j in range(elements):
            idx = link_nodes[i][j] + link_nodes[i][j + 1]
            keep = [a for a, d in enumerate(idx) if d is not None]
            glob = [idx[a] for a in keep]
            K[np.ix_(glob, glob)] += k[np.ix_(keep, keep)]
            M[np.ix_(glob, glob)] += m[np.ix_(keep, keep)]
    base, elbow, root2 = link_nodes[0][0], link_nodes[0][-1], link_nodes[1][0]
    tip = link_nodes[1][-1]
    if base[2] is not None:
        M[base[2], base[2]] += p.hub_inertia[0]
    for d in elbow[:2]:
        M[d, d] += p.elbow_mass
    M[root2[2], root2[2]] += p.hub_inertia[1]
    for d in tip[:2]:
        M[d, d] += p.payload_mass
    M[tip[2], tip[2]] += p.payload_inertia
    values = eigh(K, M, eigvals_only=True)
    omega = np.sqrt(np.clip(values, 0.0, None))
    return omega[2:] if joints == "free" else omega


__all__ = ["arm_frequencies"]
