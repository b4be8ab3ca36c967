"""Generate the tree trunks of ``scenarios/forest.yaml``, the stand-in for the paper's natural
scene (Meyer et al. 2016, Fig. 3F, laser scans of a real forest).

Writes one OBJ, ``scenarios/forest/trunks.obj`` (metres, z up, the ground is z = 0), holding
every trunk as a closed triangle mesh: vertical, radius varying smoothly with height and angle
(a few angular harmonics whose amplitudes drift along the trunk), a root flare, a slight lean
and bend, a top cap. Trunks are placed at random in :data:`REGION` (seeded), at least
:data:`GAP` apart surface to surface (the forest is passable everywhere), at least
:data:`CLEAR_RADIUS` from the start S and goal G; S and G are :data:`START` and :data:`GOAL`,
48.83 m apart (the paper's |SG|). Deterministic: the same seed writes the same bytes.

    .venv/bin/python scenarios/make_forest.py            # -> scenarios/forest/trunks.obj
    .venv/bin/python scenarios/make_forest.py --out /tmp/forest --seed 3

Uses numpy and trimesh only (trimesh checks each trunk is a closed, outward-facing solid).
"""

from __future__ import annotations

import argparse
import math
import sys
from collections import deque
from dataclasses import dataclass
from pathlib import Path

import numpy as np

#: default seed of the committed forest
SEED = 2026
#: start S and goal G [m] (body centre); |SG| = 48.83 m
START = (-24.415, 0.0)
GOAL = (24.415, 0.0)
#: where trunk bases go (xmin, ymin, xmax, ymax) [m]: ~10 m of forest beyond S and G, 14 m
#: either side of the S-G line; beyond it the untextured ground runs to the horizon
REGION = (-34.0, -14.0, 34.0, 14.0)
#: trunks per square metre (mean base spacing ~4.7 m)
DENSITY = 0.045
#: nominal (breast-height) radius range [m], log-uniform: more thin trunks than thick ones
RADIUS = (0.15, 0.6)
#: trunk height range [m]
HEIGHT = (9.0, 11.0)
#: smallest surface-to-surface gap between two trunks' footprints [m]
GAP = 2.0
#: no trunk footprint comes closer than this to S or G [m]
CLEAR_RADIUS = 2.5
#: the scenario's collision margin [m]: the camera closer than this to a trunk is a collision
COLLISION_MARGIN = 0.5
#: the straight S -> G walk must pass within COLLISION_MARGIN of at least this many trunks
MIN_BLOCKING = 3
#: largest lean from the vertical [deg]
MAX_LEAN_DEG = 1.5
#: largest sideways bow of the trunk axis [m]
MAX_BEND = 0.12
#: largest gap between a trunk's cross-section and its polygon [m] (sets the segment count)
CHORD_ERROR = 0.02
#: vertical spacing of the vertex rings above the root flare [m]
RING_SPACING = 1.2
#: written coordinates are rounded to this many decimals (1 mm)
DIGITS = 3


@dataclass(frozen=True)
class Trunk:
    """One trunk: base centre (x, y) [m] on the ground, nominal radius [m], height [m], its
    vertices (n, 3) and triangles (m, 3, 0-based) in the world frame, and its footprint radius
    (largest horizontal distance of a vertex from the base centre) [m]."""

    center: tuple[float, float]
    radius: float
    height: float
    vertices: np.ndarray
    faces: np.ndarray
    footprint: float


def trunk_geometry(
    center: tuple[float, float], radius: float, height: float, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (n, 3) and outward triangles (m, 3) of one irregular trunk standing at
    ``center`` on z = 0: rings of ``segments`` vertices at heights ``z``, a bottom and a top
    cap (a centre vertex each; the bottom centre is exactly ``center``)."""
    # segments: the polygon within CHORD_ERROR of the widest (flared) cross-section
    widest = 1.25 * radius
    segments = max(6, math.ceil(math.pi / math.acos(1.0 - CHORD_ERROR / widest)))
    # rings: close together at the root flare, RING_SPACING apart above
    upper = np.linspace(0.8, height, max(2, math.ceil((height - 0.8) / RING_SPACING) + 1))
    z = np.concatenate([[0.0, 0.15, 0.4], upper])
    theta = 2 * math.pi * np.arange(segments) / segments + rng.uniform(0, 2 * math.pi)

    # smooth irregularity: angular harmonics k = 1..4 whose cosine/sine amplitudes drift along
    # the trunk (a sum of three height waves each), stronger at the root (buttresses)
    log_r = np.zeros((len(z), segments))
    for k in range(1, 5):
        sigma = 0.09 / k
        for trig in (np.cos, np.sin):
            wavelengths = rng.uniform([3.0, 5.0, 9.0], [5.0, 9.0, 17.0])
            phases = rng.uniform(0, 2 * math.pi, 3)
            weights = rng.normal(0.0, 1.0, 3) / math.sqrt(3)
            amplitude = sigma * np.sum(
                weights * np.cos(2 * math.pi * z[:, None] / wavelengths + phases), axis=1
            )
            amplitude *= 1.0 + 1.5 * np.exp(-z / 0.4) * (k >= 3)
            log_r += amplitude[:, None] * trig(k * theta)[None, :]
    log_r = np.clip(log_r, -0.3, 0.3)
    taper = 1.0 - 0.2 * z / height
    flare = 1.0 + 0.25 * np.exp(-z / 0.35)
    rho = radius * (taper * flare)[:, None] * np.exp(log_r)

    # axis: a slight lean plus a bow, both in random directions; the base stays at ``center``
    lean = math.tan(math.radians(min(abs(rng.normal(0.0, 0.8)), MAX_LEAN_DEG)))
    lean_direction = rng.uniform(0, 2 * math.pi)
    bend = rng.uniform(0.0, MAX_BEND)
    bend_direction = rng.uniform(0, 2 * math.pi)
    bow = bend * np.sin(math.pi * z / height)
    axis_x = center[0] + lean * z * math.cos(lean_direction) + bow * math.cos(bend_direction)
    axis_y = center[1] + lean * z * math.sin(lean_direction) + bow * math.sin(bend_direction)

    ring_x = axis_x[:, None] + rho * np.cos(theta)[None, :]
    ring_y = axis_y[:, None] + rho * np.sin(theta)[None, :]
    ring_z = np.broadcast_to(z[:, None], rho.shape)
    rings = np.stack([ring_x, ring_y, ring_z], axis=-1).reshape(-1, 3)
    bottom = [axis_x[0], axis_y[0], 0.0]
    top = [axis_x[-1], axis_y[-1], height]
    vertices = np.concatenate([rings, [bottom, top]])

    n_rings = len(z)
    i = np.arange(n_rings - 1)[:, None] * segments
    j = np.arange(segments)[None, :]
    a, b = i + j, i + (j + 1) % segments  # this ring
    c, d = a + segments, b + segments  # the ring above
    side = np.concatenate([np.stack([a, b, d], -1), np.stack([a, d, c], -1)]).reshape(-1, 3)
    bottom_index, top_index = n_rings * segments, n_rings * segments + 1
    last = (n_rings - 1) * segments
    caps_bottom = np.stack(
        [
            np.full(segments, bottom_index),
            (np.arange(segments) + 1) % segments,
            np.arange(segments),
        ],
        -1,
    )
    caps_top = np.stack(
        [
            np.full(segments, top_index),
            last + np.arange(segments),
            last + (np.arange(segments) + 1) % segments,
        ],
        -1,
    )
    faces = np.concatenate([side, caps_bottom, caps_top]).astype(np.int64)
    return vertices, faces


def _check_solid(vertices: np.ndarray, faces: np.ndarray) -> None:
    import trimesh

    mesh = trimesh.Trimesh(vertices, faces, process=False)
    if not (mesh.is_watertight and mesh.is_winding_consistent and mesh.volume > 0):
        raise RuntimeError("make_forest: a trunk is not a closed outward-facing solid")


def segment_distance(points: np.ndarray, a: tuple, b: tuple) -> np.ndarray:
    """Horizontal distance [m] from each point (n, 2) to the segment a-b."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    ab = b - a
    t = np.clip((points - a) @ ab / (ab @ ab), 0.0, 1.0)
    return np.linalg.norm(points - (a + t[:, None] * ab), axis=1)


def plan_forest(seed: int = SEED) -> list[Trunk]:
    """Place the trunks (deterministic for ``seed``); see the module docstring."""
    rng = np.random.default_rng(seed)
    xmin, ymin, xmax, ymax = REGION
    count = round(DENSITY * (xmax - xmin) * (ymax - ymin))
    trunks: list[Trunk] = []
    tries = 0
    while len(trunks) < count:
        tries += 1
        if tries > 200 * count:
            raise RuntimeError(f"make_forest: only {len(trunks)} of {count} trunks fit")
        center = (float(rng.uniform(xmin, xmax)), float(rng.uniform(ymin, ymax)))
        radius = float(math.exp(rng.uniform(math.log(RADIUS[0]), math.log(RADIUS[1]))))
        height = float(rng.uniform(*HEIGHT))
        vertices, faces = trunk_geometry(center, radius, height, rng)
        vertices = np.round(vertices, DIGITS) + 0.0  # + 0.0: no negative zeros
        footprint = float(np.max(np.linalg.norm(vertices[:, :2] - center, axis=1)))
        if any(math.dist(center, point) < footprint + CLEAR_RADIUS for point in (START, GOAL)):
            continue
        if any(math.dist(center, t.center) < footprint + t.footprint + GAP for t in trunks):
            continue
        trunks.append(Trunk(center, radius, height, vertices, faces, footprint))
    return trunks


def blocking_trunks(trunks: list[Trunk], margin: float = COLLISION_MARGIN) -> list[int]:
    """Indices of the trunks a straight S -> G walk passes within ``margin`` of."""
    return [
        i
        for i, t in enumerate(trunks)
        if np.min(segment_distance(t.vertices[:, :2], START, GOAL)) < margin
    ]


def passable(trunks: list[Trunk], clearance: float = 0.6, cell: float = 0.2) -> bool:
    """Whether S and G are connected on a grid of ``cell`` [m] through cells at least
    ``clearance`` [m] from every trunk footprint (a circle of radius ``footprint``)."""
    xmin, ymin, xmax, ymax = REGION
    xs = np.arange(xmin - 2, xmax + 2, cell)
    ys = np.arange(ymin - 2, ymax + 2, cell)
    gx, gy = np.meshgrid(xs, ys, indexing="ij")
    free = np.ones(gx.shape, bool)
    for t in trunks:
        free &= np.hypot(gx - t.center[0], gy - t.center[1]) >= t.footprint + clearance

    def cell_of(point):
        return int(round((point[0] - xs[0]) / cell)), int(round((point[1] - ys[0]) / cell))

    start, goal = cell_of(START), cell_of(GOAL)
    seen = np.zeros_like(free)
    seen[start] = True
    queue = deque([start])
    while queue:
        i, j = queue.popleft()
        if (i, j) == goal:
            return True
        for ni, nj in ((i + 1, j), (i - 1, j), (i, j + 1), (i, j - 1)):
            if 0 <= ni < free.shape[0] and 0 <= nj < free.shape[1]:
                if free[ni, nj] and not seen[ni, nj]:
                    seen[ni, nj] = True
                    queue.append((ni, nj))
    return False


def obj_text(trunks: list[Trunk], seed: int) -> str:
    """The OBJ file: a header, then per trunk a comment line, its vertices and faces."""
    lines = [
        "# Tree trunks of scenarios/forest.yaml, written by scenarios/make_forest.py",
        f"# seed {seed}, {len(trunks)} trunks; metres, z up, ground z = 0; S {list(START)},"
        f" G {list(GOAL)}",
    ]
    offset = 1
    for i, t in enumerate(trunks):
        lines.append(
            f"# trunk {i}: base ({t.center[0]:.3f}, {t.center[1]:.3f}), radius {t.radius:.3f},"
            f" height {t.height:.3f}"
        )
        lines += [f"v {x:.{DIGITS}f} {y:.{DIGITS}f} {z:.{DIGITS}f}" for x, y, z in t.vertices]
        lines += [f"f {a + offset} {b + offset} {c + offset}" for a, b, c in t.faces]
        offset += len(t.vertices)
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", default=str(Path(__file__).resolve().parent / "forest"))
    parser.add_argument("--seed", type=int, default=SEED)
    args = parser.parse_args(argv)
    trunks = plan_forest(args.seed)
    for t in trunks:
        _check_solid(t.vertices, t.faces)
    blocking = blocking_trunks(trunks)
    if len(blocking) < MIN_BLOCKING:
        print(
            f"make_forest: the S-G line meets only {len(blocking)} trunks (< {MIN_BLOCKING});"
            " try another --seed",
            file=sys.stderr,
        )
        return 1
    if not passable(trunks):
        print("make_forest: no free path from S to G; try another --seed", file=sys.stderr)
        return 1
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    path = out / "trunks.obj"
    path.write_text(obj_text(trunks, args.seed))
    vertices = sum(len(t.vertices) for t in trunks)
    faces = sum(len(t.faces) for t in trunks)
    print(
        f"{path}: {len(trunks)} trunks, {vertices} vertices, {faces} triangles,"
        f" {path.stat().st_size / 1e6:.2f} MB; S-G line blocked by trunks {blocking}"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
