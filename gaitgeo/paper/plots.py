"""Figures of the paper reproduction (matplotlib, imported only when plotting)."""

import numpy as np

from .._plotting import pyplot as _plt
from .._plotting import save as _save
from ..gait import LIPM_SEGMENTS
from .optimality import PLANNERS
from .planners import CUBIC_R2R, GEODESIC, GEODESIC_R2R, JACOBI


def lipm_segments(cycle, paths):
    """Figs. 3-5: θ(s) and h(s) of each geodesic segment, and the segment in Cartesian."""
    plt = _plt()

    for k, ((a, b), path) in enumerate(zip(LIPM_SEGMENTS, paths)):
        geo = cycle.segments[k]
        s = np.linspace(0, 1, 201)
        q = np.asarray(geo.evaluate(s))
        com = np.asarray(cycle.model.cartesian(q))
        fig, axes = plt.subplots(1, 2, figsize=(9, 3.5))
        axes[0].plot(s, q[:, 0], label="θ (rad)")
        axes[0].plot(s, q[:, 1], label="h (m)")
        axes[0].set_xlabel("s")
        axes[0].set_title(f"Geodesic {a}→{b} in (θ, h)")
        axes[0].legend()
        axes[1].plot(com[:, 0], com[:, 1], label="centre of mass")
        for i, lab in ((0, f"point {a}"), (-1, f"point {b}")):
            axes[1].plot([0, com[i, 0]], [0, com[i, 1]], "k-", lw=1)
            axes[1].plot(com[i, 0], com[i, 1], "o", label=lab)
        axes[1].set_aspect("equal")
        axes[1].set_xlabel("x (m)")
        axes[1].set_ylabel("z (m)")
        axes[1].set_title("In Cartesian: a straight line")
        axes[1].legend(fontsize=8)
        _save(fig, path)


def lipm_cycle(cycle, path):
    """Fig. 6: the whole walking cycle, centre of mass and legs, plus θ, h over time."""
    plt = _plt()
    d = cycle.sample(101)
    fig, axes = plt.subplots(2, 1, figsize=(9, 6))
    ax = axes[0]
    ax.plot(d["x"], d["z"], "C0-", lw=2, label="centre of mass")
    for i in range(0, len(d["t"]), 25):
        ax.plot([d["foot_x"][i], d["x"][i]], [0, d["z"][i]], "k-", lw=0.6, alpha=0.5)
    ax.axhline(0, color="0.5", lw=0.8)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("z (m)")
    ax.set_title("LIPM walking cycle: segments 0→1, 2→3, 4→5 (support exchange between)")
    ax.legend()
    axes[1].plot(d["t"], d["theta"], label="θ (rad)")
    axes[1].plot(d["t"], d["h"], label="h (m)")
    axes[1].set_xlabel("t (s)")
    axes[1].legend()
    _save(fig, path)


def swing_leg_geodesic(cmp, path):
    """Fig. 9: the three joint angles along the geodesic 0→1, and the leg's stick figure."""
    plt = _plt()

    leg, geo = cmp.leg, cmp.geodesic
    s = np.linspace(0, 1, 201)
    q = np.asarray(geo.evaluate(s))
    spline = cmp.trajectories[CUBIC_R2R]
    qs = np.asarray(spline.sample(201).q)
    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    for j, name in enumerate(leg.joint_names):
        axes[0].plot(s, q[:, j], f"C{j}-", label=f"{name} (geodesic)")
        axes[0].plot(s, qs[:, j], f"C{j}:", label=f"{name} (cubic, rest-to-rest)")
    axes[0].set_xlabel("s  (= t / T for the uniform geodesic)")
    axes[0].set_ylabel("joint angle (rad)")
    axes[0].set_title("Swing-leg geodesic, state 0 → state 1")
    axes[0].legend(fontsize=7)
    for i, si in enumerate(np.linspace(0, 1, 6)):
        pts = np.asarray(leg.joint_positions(geo.evaluate(si)))
        axes[1].plot(pts[:, 0], pts[:, 1], "o-", color=str(0.7 - 0.13 * i), lw=1.5)
    axes[1].set_aspect("equal")
    axes[1].set_xlabel("x (m)")
    axes[1].set_ylabel("z (m)")
    axes[1].set_title("Leg at s = 0, 0.2, …, 1 (hip at origin)")
    _save(fig, path)


def _per_joint(cmp, path, key, ylabel, title):
    plt = _plt()

    leg = cmp.leg
    n = len(leg.joint_names)
    fig, axes = plt.subplots(n, 2, figsize=(10, 2.4 * n), sharex=True)
    for col, name in enumerate((CUBIC_R2R, GEODESIC)):
        e = cmp.efforts[name]
        t, y = np.asarray(e.t), np.asarray(getattr(e, key))
        for j in range(n):
            ax = axes[j, col]
            ax.plot(t, y[:, j], f"C{col}")
            ax.set_title(f"joint {j + 1} ({leg.joint_names[j]}): {name}", fontsize=9)
            ax.set_ylabel(ylabel)
        axes[-1, col].set_xlabel("t (s)")
    for j in range(n):  # same scale left and right, as the paper's paired figures
        lo = min(axes[j, 0].get_ylim()[0], axes[j, 1].get_ylim()[0])
        hi = max(axes[j, 0].get_ylim()[1], axes[j, 1].get_ylim()[1])
        axes[j, 0].set_ylim(lo, hi)
        axes[j, 1].set_ylim(lo, hi)
    fig.suptitle(title, fontsize=10)
    _save(fig, path)


def swing_leg_currents(cmp, path):
    """Figs. 10-15 analogue: motor currents per joint, cubic spline beside geodesic."""
    _per_joint(
        cmp,
        path,
        "current",
        "current (A)",
        f"Motor currents with gravity (motor model defaults), T = {cmp.duration:g} s",
    )


def swing_leg_torques(cmp, path):
    """Inertial torques (no gravity) per joint: what the geodesic removes."""
    _per_joint(
        cmp,
        path,
        "torque_inertial",
        "torque (N m)",
        f"Inertial torques M q̈ + C q̇ (no gravity), T = {cmp.duration:g} s",
    )


def design_convergence(path, history):
    """A design study's convergence: objective and projected gradient per iteration."""
    plt = _plt()
    k = np.arange(len(history["value"]))
    fig, (a, b) = plt.subplots(1, 2, figsize=(9, 3.5))
    a.plot(k, history["value"], "o-", ms=3)
    a.set_xlabel("iteration")
    a.set_ylabel("objective")
    a.set_title("objective")
    b.semilogy(k, np.maximum(np.asarray(history["projected_gradient"], float), 1e-300), "o-", ms=3)
    b.set_xlabel("iteration")
    b.set_ylabel("max |projected gradient| (scaled)")
    b.set_title("stationarity")
    _save(fig, path)


def optimality(study, path):
    """Each planner's ∫τᵀτ dt over the optimum with the same boundary conditions, and its
    mechanical work (and the least work) over its hard lower bound |ΔT + ΔV|, against
    the duration."""
    plt = _plt()

    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 4))
    T = study.durations
    ratio = study.ratio
    for p in PLANNERS:
        r = ratio[p]["torque_sq"]
        if np.any(np.isfinite(r)):
            a.semilogy(T, r, "o-", ms=4, label=p)
        # The passive motion's bound is zero (energy conserved) and its work the
        # interpolant's residual: their ratio says nothing (it was 100-440 here).
        w = study.values[p]["work"] / study.energy_bound[p]
        if p != JACOBI and np.any(np.isfinite(w)):
            b.plot(T, w, "o-", ms=4, label=p)
    a.axhline(1.0, color="k", lw=0.8)
    a.set_xlabel("duration (s)")
    a.set_ylabel("∫τᵀτ dt / minimum (same boundary conditions)")
    a.set_title("distance from the least ∫τᵀτ dt (gravity included)")
    a.legend(fontsize=7)
    least = study.optimum[GEODESIC_R2R]["work"] / study.energy_bound[GEODESIC_R2R]
    b.plot(T, least, "k--", lw=1.2, label="least work, rest to rest")
    b.axhline(1.0, color="k", lw=0.8)
    b.legend(fontsize=7)
    b.set_xlabel("duration (s)")
    b.set_ylabel("∫Σ|τᵢq̇ᵢ| dt / |ΔT + ΔV|")
    b.set_title("mechanical work over its lower bound")
    _save(fig, path)
