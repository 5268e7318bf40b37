"""The figures of `gaitgeo walk` (matplotlib, imported only when plotting): foot heights,
a top view of the COM and zero-moment point over the support polygons, joint angles,
torques, a stick figure from the side and the front, and an animated GIF."""

import os

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._custom_types import Array
from .._io import atomic_write
from .._plotting import pyplot as _plt
from .._plotting import save as _save
from .check import WalkCheck, _hull
from .planner import WalkingMotion
from .robot import Walker

#: Frames per second of the GIF (every `1 / (fps · dt)`-th sample).
GIF_FPS = 12


def skeleton(walker: Walker, motion: WalkingMotion, every: int = 1) -> np.ndarray:
    """The robot as points `(M, 2, 5, 3)` (world, m) every `every` samples: per leg, the
    pelvis, the hip, knee and ankle joints and the sole frame. One compiled program
    per walk length (every sample, sliced after), so the stick figure and the GIF
    share it."""
    x = jnp.concatenate([motion.base_position, motion.q], axis=1)
    return np.asarray(_skeleton(walker, x))[::every]


@eqx.filter_jit
def _skeleton(walker: Walker, x: Array) -> Array:
    legs = walker.body.legs
    n = walker.n_joints // 2

    def points(x):
        _, origins = legs.kinematics(x[3:])
        (_, left), (_, right) = (legs.frame_pose(x[3:], f) for f in walker.feet)
        rows = []
        for s, sole in ((0, left), (1, right)):
            joints = origins[s * n + jnp.asarray([0, 3, 4])]
            rows.append(jnp.concatenate([jnp.zeros((1, 3), x.dtype), joints, sole[None]]) + x[:3])
        return jnp.stack(rows)

    return jax.vmap(points)(x)


def _support(walker: Walker, motion: WalkingMotion, i: int) -> np.ndarray:
    corners = []
    for s in (0, 1):
        if bool(motion.contact[i, s]):
            rot = jnp.eye(3, dtype=motion.feet.dtype)
            corners.append(np.asarray(walker.sole_corners_world(rot, motion.feet[i, s]))[:, :2])
    return _hull(np.concatenate(corners))


def plot_feet(motion: WalkingMotion, check: WalkCheck, path: str) -> None:
    plt = _plt()
    fig, ax = plt.subplots(figsize=(8, 3.2))
    t = np.asarray(motion.t)
    for s, side in enumerate(("left", "right")):
        ax.plot(t, 100 * np.asarray(motion.feet[:, s, 2] - motion.feet[0, s, 2]), label=side)
    ax.set_xlabel("t (s)")
    ax.set_ylabel("sole frame height (cm)")
    ax.set_title(
        f"Foot heights ({motion.swing} swings); least mid-swing sole corner "
        f"{100 * check.mid_swing.min():.1f} cm"
    )
    ax.legend()
    _save(fig, path)


def plot_top(walker: Walker, motion: WalkingMotion, check: WalkCheck, path: str) -> None:
    plt = _plt()
    fig, ax = plt.subplots(figsize=(9, 4))
    steps = motion.footsteps
    for k in range(steps.steps + 1):  # the single-support polygons, and the start's
        i = motion.sample(steps.step_start(k) + 0.5 * steps.step_duration)
        i = min(i, motion.t.shape[0] - 1)
        poly = _support(walker, motion, i)
        ax.fill(poly[:, 0], poly[:, 1], color="0.85", edgecolor="0.5", lw=0.8)
    com, zmp = np.asarray(motion.com), check.zmp
    ax.plot(com[:, 0], com[:, 1], label="COM")
    ax.plot(zmp[:, 0], zmp[:, 1], label="ZMP (Pinocchio)", lw=0.9)
    ref = np.asarray(motion.zmp_reference)
    ax.plot(ref[:, 0], ref[:, 1], "--", label="ZMP reference", lw=0.8)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(f"Top view: least ZMP margin {100 * check.zmp_margin.min():.1f} cm")
    ax.legend(fontsize=8, loc="upper left")
    _save(fig, path)


def plot_series(walker: Walker, motion: WalkingMotion, values, unit: str, title: str, path):
    plt = _plt()
    fig, axes = plt.subplots(1, 2, figsize=(11, 3.6), sharey=True)
    n = walker.n_joints // 2
    t = np.asarray(motion.t)
    for s, (ax, side) in enumerate(zip(axes, ("left", "right"))):
        for j in range(n):
            name = walker.body.joint_names[s * n + j]
            ax.plot(t, np.asarray(values)[:, s * n + j], label=name, lw=0.9)
        ax.set_title(f"{title}, {side} leg")
        ax.set_xlabel("t (s)")
        ax.legend(fontsize=6)
    axes[0].set_ylabel(unit)
    _save(fig, path)


def plot_stick(walker: Walker, motion: WalkingMotion, path: str, snapshots: int = 12) -> None:
    plt = _plt()
    n = motion.t.shape[0]
    every = max(1, n // snapshots)
    pts = skeleton(walker, motion, every)
    fig, (side, front) = plt.subplots(1, 2, figsize=(11, 4), gridspec_kw={"width_ratios": [3, 1]})
    colours = ("tab:blue", "tab:red")
    for frame in pts:
        for s in (0, 1):
            side.plot(frame[s, :, 0], frame[s, :, 2], color=colours[s], lw=1, alpha=0.7)
            front.plot(frame[s, :, 1], frame[s, :, 2], color=colours[s], lw=1, alpha=0.4)
    for ax, label in ((side, "x (m)"), (front, "y (m)")):
        ax.axhline(0.0, color="k", lw=0.8)
        ax.set_aspect("equal")
        ax.set_xlabel(label)
    side.set_ylabel("z (m)")
    side.set_title("Side view (left leg blue)")
    front.set_title("Front view")
    _save(fig, path)


def write_gif(walker: Walker, motion: WalkingMotion, path: str) -> None:
    """The walk animated (side and front views), `GIF_FPS` frames per second.

    The axes are drawn once; each frame restores them and draws only the legs and the
    title (blitting), and every frame takes the first one's palette: 15 ms a frame,
    against 270 ms through matplotlib's `PillowWriter`."""
    plt = _plt()
    from PIL import Image  # matplotlib's own dependency, optional like it

    dt = float(motion.t[1] - motion.t[0])
    every = max(1, round(1.0 / (GIF_FPS * dt)))
    pts = skeleton(walker, motion, every)
    fig, (side, front) = plt.subplots(1, 2, figsize=(8, 3.4), gridspec_kw={"width_ratios": [3, 1]})
    lo, hi = pts[..., 0].min() - 0.2, pts[..., 0].max() + 0.2
    top = pts[..., 2].max() + 0.1
    side.set_xlim(lo, hi)
    front.set_xlim(pts[..., 1].min() - 0.2, pts[..., 1].max() + 0.2)
    colours = ("tab:blue", "tab:red")
    lines = []
    for ax in (side, front):
        ax.set_ylim(-0.05, top)
        ax.set_aspect("equal")
        ax.axhline(0.0, color="k", lw=0.8)
        lines.append([ax.plot([], [], color=c, lw=2, marker="o", ms=3)[0] for c in colours])
    title = side.set_title(f"{walker.name}, t = 0.00 s")
    fig.tight_layout()
    canvas = fig.canvas
    title.set_visible(False)
    canvas.draw()
    background = canvas.copy_from_bbox(fig.bbox)
    title.set_visible(True)
    frames = []
    for k in range(pts.shape[0]):
        canvas.restore_region(background)
        for s in (0, 1):
            lines[0][s].set_data(pts[k, s, :, 0], pts[k, s, :, 2])
            lines[1][s].set_data(pts[k, s, :, 1], pts[k, s, :, 2])
        title.set_text(f"{walker.name}, t = {k * every * dt:.2f} s")
        for artist in (*lines[0], *lines[1], title):
            artist.axes.draw_artist(artist)
        frames.append(Image.fromarray(np.asarray(canvas.buffer_rgba())[..., :3].copy()))
    plt.close(fig)
    palette = frames[0].quantize(colors=255)
    frames = [f.quantize(palette=palette, dither=Image.Dither.NONE) for f in frames]

    def write(tmp):
        frames[0].save(
            tmp,
            format="GIF",
            save_all=True,
            append_images=frames[1:],
            duration=round(1000 / GIF_FPS),
            loop=0,
        )

    atomic_write(path, write)


def write_figures(out: str, walker: Walker, motion: WalkingMotion, check: WalkCheck, gif=True):
    """Every figure of a walk into the folder `out` (PNG, and `walk.gif`)."""
    plot_feet(motion, check, os.path.join(out, "feet.png"))
    plot_top(walker, motion, check, os.path.join(out, "top_view.png"))
    plot_series(walker, motion, motion.q, "rad", "Joint angles", os.path.join(out, "joints.png"))
    plot_series(walker, motion, check.torque, "N m", "Torques", os.path.join(out, "torques.png"))
    plot_stick(walker, motion, os.path.join(out, "stick.png"))
    if gif:
        write_gif(walker, motion, os.path.join(out, "walk.gif"))
