"""Run metrics: trajectory, goal, every collision rule, and the run's summary and plot.

Every run reports each collision rule (:data:`orchestrator.scenario.COLLISION_RULES`), whether
or not it stops the run:

- ``contact``: the scenario's ``robot.contact`` signal (physical contact in the dynamics)
  turns true; only where the obstacles are physical (``world.obstacles``).
- ``camera_touch``: the camera's horizontal distance to an obstacle surface reaches 0.
- ``camera_margin``: the camera comes within ``world.collision_margin`` of an obstacle's
  surface (paper, Fig. 3A-D: for the r = 1 m cylinder and margin 0.5 m, within 1.5 m of its
  centre).
- ``body_overlap``: the ``robot.overlap`` signal (how deep a robot link overlaps an obstacle
  [m], from the dynamics' geometry) is above 0; reported with its deepest value and how long
  it lasted (the sum of the sample periods with an overlap).

``robot.collision_rules`` names the rules that end a run (with ``stop_on_collision``). Goal
reached: the body centre comes within ``world.goal.radius`` of the goal.
"""

from __future__ import annotations

import functools
import json
import math
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from components.world import yaw_from_pose
from orchestrator.environment import software_environment
from orchestrator.scenario import COLLISION_RULES, Scenario


@dataclass
class RuleHit:
    """The first time [ns] a collision rule held, and the obstacle it names ("" if none)."""

    t_ns: int
    obstacle: str = ""


@dataclass
class RunMetrics:
    """Accumulates the robot's path from observed pose samples and decides goal/collision."""

    scenario: Scenario
    trajectory: list[tuple[int, float, float, float]] = field(default_factory=list)  # t, x, y, yaw
    camera_track: list[tuple[float, float]] = field(default_factory=list)
    min_clearance: float = math.inf
    nearest_obstacle: str = ""
    hits: dict[str, RuleHit] = field(default_factory=dict)  # rule -> its first hit
    overlap_max_m: float = 0.0
    overlap_ns: int = 0  # how long a robot link overlapped an obstacle
    _overlap_last_ns: int | None = None

    def observe(self, component: str, variable: str, t_ns: int, value: np.ndarray) -> None:
        robot = self.scenario.robot
        ref = (component, variable)
        if robot.body_pose and ref == (robot.body_pose.component, robot.body_pose.variable):
            self.trajectory.append((t_ns, float(value[0]), float(value[1]), yaw_from_pose(value)))
        if robot.camera_pose and ref == (robot.camera_pose.component, robot.camera_pose.variable):
            world = self.scenario.world
            point = (float(value[0]), float(value[1]))
            self.camera_track.append(point)
            if world is not None:
                distance, name = world.clearance_at(*point)
                if distance < self.min_clearance:
                    self.min_clearance, self.nearest_obstacle = distance, name
                if distance < world.collision_margin:
                    self._hit("camera_margin", t_ns, name)
                if distance <= 0.0:
                    self._hit("camera_touch", t_ns, name)
        if robot.contact and ref == (robot.contact.component, robot.contact.variable):
            if bool(np.any(value)):
                self._hit("contact", t_ns)
        if robot.overlap and ref == (robot.overlap.component, robot.overlap.variable):
            depth = float(np.max(value)) if np.size(value) else 0.0
            if depth > 0.0:
                self._hit("body_overlap", t_ns)
                self.overlap_max_m = max(self.overlap_max_m, depth)
                if self._overlap_last_ns is not None:
                    self.overlap_ns += t_ns - self._overlap_last_ns
            self._overlap_last_ns = t_ns

    def _hit(self, rule: str, t_ns: int, obstacle: str = "") -> None:
        if rule not in self.hits:
            self.hits[rule] = RuleHit(t_ns, obstacle)

    #: which rule names a collision when several first hold at one tick (the camera's
    #: obstacle before a bare contact flag)
    NAMING_ORDER = ("camera_margin", "camera_touch", "contact", "body_overlap")

    def first_stop(self) -> tuple[str, RuleHit] | None:
        """The stopping rule that held first (ties: :attr:`NAMING_ORDER`) and its hit."""
        held = [
            (self.hits[rule].t_ns, self.NAMING_ORDER.index(rule), rule)
            for rule in self.stopping_rules
            if rule in self.hits
        ]
        if not held:
            return None
        _, _, rule = min(held)
        return rule, self.hits[rule]

    @property
    def collided_with(self) -> str:
        """What the first stopping rule that held names: the obstacle the camera came too
        near, ``contact`` (physical) or ``body_overlap``; "" while none held."""
        first = self.first_stop()
        if first is None:
            return ""
        rule, hit = first
        return hit.obstacle or rule

    @functools.cached_property
    def stopping_rules(self) -> tuple[str, ...]:
        """The rules that end this run (``robot.collision_rules``), in COLLISION_RULES order;
        made once, since :meth:`verdict` asks at every tick."""
        chosen = self.scenario.robot.collision_rules
        return tuple(rule for rule in COLLISION_RULES if rule in chosen)

    def available(self, rule: str) -> bool:
        """Whether this run can report ``rule``: contact needs a contact signal and physical
        obstacles, the camera rules a camera pose and a world, body_overlap an overlap signal."""
        robot, world = self.scenario.robot, self.scenario.world
        if rule == "contact":
            return robot.contact is not None and (world is None or world.physical_obstacles)
        if rule in ("camera_touch", "camera_margin"):
            return robot.camera_pose is not None and world is not None
        return robot.overlap is not None

    def goal_reached(self) -> bool:
        world = self.scenario.world
        if world is None or world.goal is None or not self.trajectory:
            return False
        _, x, y, _ = self.trajectory[-1]
        return world.goal_distance((x, y)) <= world.goal.radius

    def path_length(self) -> float:
        if len(self.trajectory) < 2:
            return 0.0
        xy = np.array([(x, y) for _, x, y, _ in self.trajectory])
        return float(np.sum(np.linalg.norm(np.diff(xy, axis=0), axis=1)))

    def verdict(self, latest: dict) -> tuple[str, str] | None:
        """Stop reason (outcome, text) once a stop condition holds, else None."""
        robot = self.scenario.robot
        first = self.first_stop() if robot.stop_on_collision else None
        if first is not None:
            rule, hit = first
            what = {
                "contact": "an obstacle (physical contact)",
                "body_overlap": "an obstacle (a robot link overlaps it)",
            }.get(rule, hit.obstacle)
            return "collision", f"collision with {what}"
        if robot.stop_on_goal and self.goal_reached():
            return "goal_reached", "reached the goal"
        for condition in self.scenario.stop_when:
            value = latest.get((condition.signal.component, condition.signal.variable))
            if value is not None and condition.holds(float(np.ravel(value)[0])):
                return "stop_condition", f"stop condition {condition} holds"
        return None

    def rule_report(self) -> dict[str, dict | None]:
        """Per collision rule: None where the run cannot tell, else whether it held, when
        first [s] and at what; body_overlap also its deepest overlap [m] and duration [s]."""
        report: dict[str, dict | None] = {}
        for rule in COLLISION_RULES:
            if not self.available(rule):
                report[rule] = None
                continue
            hit = self.hits.get(rule)
            entry = {
                "hit": hit is not None,
                "t_s": hit.t_ns / 1e9 if hit else None,
                "obstacle": (hit.obstacle or None) if hit else None,
                "stops_run": rule in self.stopping_rules,
            }
            if rule == "camera_margin":
                entry["margin_m"] = self.scenario.world.collision_margin
            if rule == "body_overlap":
                entry["max_depth_m"] = self.overlap_max_m
                entry["duration_s"] = self.overlap_ns / 1e9
            report[rule] = entry
        return report

    def summary(self, result) -> dict:
        world = self.scenario.world
        start = world.start.position if world else (0.0, 0.0)
        final = self.trajectory[-1][1:3] if self.trajectory else None
        rules = self.rule_report()
        collided_with = self.collided_with
        out = {
            "scenario": self.scenario.name,
            "run_id": result.run_id,
            "seed": self.scenario.seed,
            "outcome": result.outcome,
            "reason": result.reason,
            "simulated_time_s": result.end_time_ns / 1e9,
            "wall_time_s": round(result.wall_time_s, 3),
            "real_time_factor": round(result.end_time_ns / 1e9 / result.wall_time_s, 3)
            if result.wall_time_s > 0
            else None,
            "steps": result.steps,
            "path_length_m": self.path_length(),
            "final_position_m": list(final) if final else None,
            "min_camera_clearance_m": None
            if math.isinf(self.min_clearance)
            else self.min_clearance,
            "nearest_obstacle": self.nearest_obstacle or None,
            "collision": bool(collided_with),
            "collided_with": collided_with or None,
            "obstacles": world.obstacles if world is not None else None,
            "collision_rules": rules,
            # each rule flat, as the sweep's and the study's tables carry them
            **{rule: (None if entry is None else entry["hit"]) for rule, entry in rules.items()},
            "body_overlap_max_m": rules["body_overlap"]["max_depth_m"]
            if rules["body_overlap"]
            else None,
            "body_overlap_s": rules["body_overlap"]["duration_s"]
            if rules["body_overlap"]
            else None,
            "recording": str(result.recording) if result.recording else None,
            # the versions that decide the last bits of every step (orchestrator.environment)
            "environment": software_environment(),
        }
        if result.outcome == "fault":
            out["failed_component"] = result.component
        if result.worst_lag_s is not None:
            out["realtime_worst_lag_s"] = round(result.worst_lag_s, 6)
        if world is not None and world.goal is not None:
            out["start_goal_distance_m"] = world.goal_distance(start)
            out["final_goal_distance_m"] = world.goal_distance(final) if final else None
            out["goal_reached"] = result.outcome == "goal_reached"
        return out


def write_trajectory(path: Path, metrics: RunMetrics) -> None:
    """The body path as CSV: t_s, x_m, y_m, yaw_rad (one row per body-pose sample)."""
    with open(path, "w") as stream:
        stream.write("t_s,x_m,y_m,yaw_rad\n")
        for t_ns, x, y, yaw in metrics.trajectory:
            stream.write(f"{t_ns / 1e9:.9g},{x:.9g},{y:.9g},{yaw:.9g}\n")


def read_trajectory(path: Path) -> np.ndarray:
    """(n, 4) array t_s, x_m, y_m, yaw_rad written by :func:`write_trajectory`."""
    data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    return data.reshape(-1, 4)


def write_summary(path: Path, summary: dict) -> None:
    path.write_text(json.dumps(summary, indent=2, default=_jsonable) + "\n")


def _jsonable(value):
    if isinstance(value, np.generic):
        return value.item()
    if hasattr(value, "__dataclass_fields__"):
        return asdict(value)
    return str(value)


def plot_trajectory(path: Path, scenario: Scenario, metrics: RunMetrics, title: str = "") -> None:
    """Top view: room, obstacles with their collision circles, start, goal and the path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Circle, Rectangle

    figure, axes = plt.subplots(figsize=(6, 6), dpi=120)
    world = scenario.world
    if world is not None:
        if world.room is not None:
            hx, hy = world.room.half_extents
            cx, cy = world.room.center
            axes.add_patch(Rectangle((cx - hx, cy - hy), 2 * hx, 2 * hy, fill=False, lw=1.5))
        for cylinder in world.cylinders:
            axes.add_patch(Circle(cylinder.center, cylinder.radius, color="0.3"))
            axes.add_patch(
                Circle(
                    cylinder.center,
                    cylinder.radius + world.collision_margin,
                    fill=False,
                    ls="--",
                    color="k",
                    lw=0.8,
                )
            )
        for mesh in world.meshes:
            from components.world import mesh_vertices_world

            vertices = mesh_vertices_world(mesh)
            axes.plot(vertices[::7, 0], vertices[::7, 1], ",", color="0.4")
        sx, sy = world.start.position
        axes.plot(sx, sy, "ks")
        axes.annotate("S", (sx, sy), textcoords="offset points", xytext=(6, 6))
        if world.goal is not None:
            gx, gy = world.goal.position
            axes.add_patch(Circle((gx, gy), world.goal.radius, fill=False, color="tab:green"))
            axes.plot(gx, gy, "g*", ms=12)
            axes.annotate("G", (gx, gy), textcoords="offset points", xytext=(6, 6))
    if metrics.trajectory:
        xy = np.array([(x, y) for _, x, y, _ in metrics.trajectory])
        axes.plot(xy[:, 0], xy[:, 1], "-", color="tab:red", lw=1.5, label="body")
    if metrics.camera_track:
        camera = np.array(metrics.camera_track)
        axes.plot(camera[:, 0], camera[:, 1], "-", color="tab:blue", lw=0.8, label="camera")
        if metrics.collided_with:
            axes.plot(*camera[-1], "x", color="tab:blue", ms=10, mew=2)
    if metrics.trajectory or metrics.camera_track:
        axes.legend(loc="lower right", fontsize=8)
    axes.set_aspect("equal")
    axes.set_xlabel("x [m]")
    axes.set_ylabel("y [m]")
    axes.set_title(title or scenario.name)
    axes.grid(alpha=0.3)
    figure.tight_layout()
    figure.savefig(path)
    plt.close(figure)
