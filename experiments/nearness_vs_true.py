"""How well does the EMD's contrast-weighted nearness follow the true nearness? (docs/nearness-vs-true.md)

For each texture frequency (``world.texture.frequency``, lattice cells per metre) this runs
``scenarios/single_cylinder.yaml`` in-process for a fixed simulated time (the first translation
phases of the head-on approach), recording ``renderer.distance`` and ``vision.nearness`` (the
fisheye intensity frames are left out), and then, **from the recording alone**:

1. maps every ``renderer.distance`` frame onto the vision block's 116 x 116 receptor grid with
   :class:`components.vision.true_nearness.TrueNearness` (the vision block's own lens and retina
   geometry, read from the recording's scenario and component description; ``--method retina``,
   the default: per-pixel 1/d through the vision block's Retina, i.e. bilinear remap + the
   1.64 deg Gaussian acceptance filter; ``--method nearest``: the nearest fisheye pixel to each
   receptor centre);
2. builds four "true" receptor maps per frame (columns of the table):

   * ``1/d``: true nearness, every surface (0 where nothing is hit);
   * ``|sin b|/d``: translational-flow-weighted nearness, b = angle between the receptor direction
     and the optical axis (the walking direction in a translation phase; ``|sin phi|`` at
     elevation 0): the relative image speed an ideal motion detector sees for pure forward
     translation;
   * ``|sin b|/d tex``: the same, on the textured surfaces only (the scenario's untextured floor,
     on which no detector can see motion, set to 0; identified by the hit point's height);
   * ``|flow|``: the ideal optic-flow magnitude [rad/s] on the textured surfaces, from the
     recorded camera motion between the previous and the current frame (translation in the
     camera frame and yaw rate, ``/dynamics/camera_pose``) and the true distances: what an ideal
     speed detector would report, including the gait's rotational image motion;

3. averages each map, and the recorded ``vision.nearness`` (mu_r, eq. 1), over elevation per
   azimuth (the eq. 2 input) and reports, over the translation-phase frames (``vision.phase ==
   0``) that are at least ``--skip`` frames after a phase switch (or the run start):

   * the per-frame Pearson correlation between the EMD profile and each true profile (median and
     interquartile range over frames);
   * the correlation over frames of the COMANV direction psi = atan2(COMANV_left,
     COMANV_forward) (eq. 2, 1/n) from the EMD map vs from ``1/d`` and from ``|flow|``, with
     the median |difference| in degrees;
   * the ratio CAN_EMD / CAN_1/d (|COMANV| of each, eq. 4; units (10-bit counts)^2 m): how the
     scale of the EMD's nearness depends on the texture.

    .venv/bin/python experiments/nearness_vs_true.py --doc docs/nearness-vs-true.md  # ~30 s
    .venv/bin/python experiments/nearness_vs_true.py --analyse-only   # re-read the recordings
    .venv/bin/python experiments/nearness_vs_true.py --frequencies 2 --stop-time 2

The markdown table is printed as the last lines; ``--doc docs/nearness-vs-true.md`` (only
when given) writes the same table and the command there (an existing "## Interpretation"
section is kept).
"""

from __future__ import annotations

import argparse
import datetime
import json
import math
import shlex
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import NamedTuple

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from components.lens import EquisolidLens  # noqa: E402
from components.sdk import wire  # noqa: E402
from components.sdk.protocol import resolve_parameters  # noqa: E402
from components.vision.controller import ControllerConfig, DirectionController  # noqa: E402
from components.vision.retina import RetinaConfig  # noqa: E402
from components.vision.true_nearness import (  # noqa: E402
    TrueNearness,
    azimuth_profile,
    comanv_direction,
    pearson,
)
from components.world import yaw_from_pose  # noqa: E402
from orchestrator.recording.mcap_file import (  # noqa: E402
    descriptions_from_recording,
    read_messages,
    read_metadata,
    read_signals,
)

SCENARIO = ROOT / "scenarios" / "single_cylinder.yaml"
FREQUENCIES = (0.5, 1.0, 2.0, 4.0, 8.0)
#: true receptor maps compared with the EMD map (key, table header)
VARIANTS = (
    ("inv_d", "1/d"),
    ("sin_d", "\\|sin b\\|/d"),
    ("sin_d_tex", "\\|sin b\\|/d tex"),
    ("flow", "\\|flow\\| tex"),
)
DOC = ROOT / "docs" / "nearness-vs-true.md"


def run_dir_of(out: Path, frequency: float) -> Path:
    return out / f"f{frequency:g}"


def hector_command(scenario: Path, run_dir: Path, frequency: float, stop_time: float) -> list[str]:
    return [
        sys.executable, "-m", "orchestrator.cli", "run", str(scenario),
        "--out", str(run_dir), "--in-process", "--quiet",
        "--set", f"world.texture.frequency={frequency:g}",
        "--set", f"stop_time={stop_time:g}",
        "--set", "record.exclude=[renderer.image]",
    ]  # fmt: skip


def run(scenario: Path, run_dir: Path, frequency: float, stop_time: float) -> None:
    command = hector_command(scenario, run_dir, frequency, stop_time)
    start = time.monotonic()
    done = subprocess.run(command, capture_output=True, text=True, stdin=subprocess.DEVNULL)
    wall = time.monotonic() - start
    last = (done.stdout.strip().splitlines() or [""])[0]
    print(f"f = {frequency:g} cells/m: {last} [script wall {wall:.0f} s]", flush=True)
    if done.returncode != 0:
        sys.stderr.write(done.stderr)
        raise SystemExit(f"hector run failed for f = {frequency:g} (exit {done.returncode})")


def _series(signals: dict, topic: str) -> tuple[np.ndarray, list[np.ndarray]]:
    samples = signals.get(topic, [])
    return np.array([t for t, _ in samples], dtype=np.int64), [v for _, v in samples]


def _quartiles(values: list[float]) -> tuple[float, float, float]:
    v = np.asarray([x for x in values if math.isfinite(x)], dtype=np.float64)
    if v.size == 0:
        return (math.nan, math.nan, math.nan)
    q25, q50, q75 = np.percentile(v, [25, 50, 75])
    return float(q50), float(q25), float(q75)


def _wrap(angle: float) -> float:
    return math.remainder(angle, 2.0 * math.pi)


class Geometry(NamedTuple):
    """What a recording's run saw with: the vision block's receptor grid and eq. 2, as the
    recorded scenario and component description set them up."""

    true: TrueNearness  #: the true maps on the receptor grid (``--method``)
    point: TrueNearness  #: the nearest-pixel sampling (``true`` itself for ``nearest``)
    sine: np.ndarray  #: |sin b| per receptor, b the angle from the optical axis
    controller: DirectionController  #: eq. 2 with the recorded run's readings
    ground_textured: bool
    frequency: float  #: the texture's, cells per metre


def geometry_of(recording: Path, method: str) -> Geometry:
    meta = read_metadata(recording)
    scenario = json.loads(meta["scenario"]["resolved"])
    world = scenario.get("world") or {}
    vision_spec = scenario["components"]["vision"]
    description = descriptions_from_recording(recording)["vision"]
    p = resolve_parameters(description, vision_spec.get("parameters") or {})
    lens = EquisolidLens(p["lens_width"], p["lens_height"], p["lens_fov_deg"])
    config = RetinaConfig(
        n_receptors=p["n_receptors"],
        spacing_deg=p["receptor_spacing_deg"],
        acceptance_deg=p["acceptance_deg"],
        oversample=p["remap_oversample"],
    )
    true = TrueNearness(lens, config, method=method)
    # eq. 2 as the recorded run computed it (recordings from before these options: camera
    # azimuths, no normalisation)
    controller = DirectionController(
        true.azimuth,
        ControllerConfig(
            fov=math.radians(config.fov_deg),
            reduction=p["comanv_reduction"],
            comanv_azimuth=p.get("comanv_azimuth", "camera"),
            normalisation=p.get("nearness_normalisation", "none"),
        ),
    )
    return Geometry(
        true=true,
        point=true if method == "nearest" else TrueNearness(lens, config, method="nearest"),
        sine=true.off_axis_sine(),
        controller=controller,
        ground_textured=bool((world.get("ground") or {}).get("texture", True)),
        frequency=float((world.get("texture") or {}).get("frequency", 2.0)),
    )


class Recorded:
    """The recording's small signals: the EMD map, the phase and COMANV per frame time, and the
    camera pose series."""

    def __init__(self, recording: Path):
        topics = ["/vision/nearness", "/vision/phase", "/vision/comanv", "/dynamics/camera_pose"]
        small = read_signals(recording, topics)
        t_vision, nearness = _series(small, "/vision/nearness")
        t_phase, phase_values = _series(small, "/vision/phase")
        t_comanv, comanv_values = _series(small, "/vision/comanv")
        self.t_pose, poses = _series(small, "/dynamics/camera_pose")
        self.phase = {int(t): int(v) for t, v in zip(t_phase, phase_values, strict=True)}
        self.comanv = {int(t): v for t, v in zip(t_comanv, comanv_values, strict=True)}
        self.emd = {int(t): m for t, m in zip(t_vision, nearness, strict=True)}
        self.poses = np.asarray(poses, dtype=np.float64)

    def pose_at(self, t_ns: int) -> np.ndarray:
        """The latest sample stamped <= t (the engine's rule)."""
        index = int(np.searchsorted(self.t_pose, t_ns, side="right")) - 1
        return self.poses[max(index, 0)]

    def translation_frames(self, skip: int) -> tuple[list[int], set[int], int]:
        """The frame times, those used (translation, >= ``skip`` frames after the last phase
        switch or the run start) and the frame period [ns]."""
        times = sorted(self.phase)
        selected: set[int] = set()
        last_switch = 0
        for k, t in enumerate(times):
            if k > 0 and self.phase[t] != self.phase[times[k - 1]]:
                last_switch = k
            if self.phase[t] == 0 and k - last_switch >= skip:
                selected.add(t)
        period = int(np.median(np.diff(times))) if len(times) > 1 else 50_000_000
        return times, selected, period


def true_maps(geometry: Geometry, distance, pose, previous, dt: float) -> tuple[dict, float, float]:
    """One frame's true receptor maps (:data:`VARIANTS`), from its distance image and the camera's
    motion since the previous frame; the rotational over the translational ideal flow (nan where
    there is no translational flow) and the yaw rate [rad/s]."""
    true = geometry.true
    yaw, yaw_before = yaw_from_pose(pose), yaw_from_pose(previous)
    c, s = math.cos(yaw), math.sin(yaw)
    dx, dy, dz = (pose[:3] - previous[:3]) / dt
    velocity = np.array([c * dx + s * dy, -s * dx + c * dy, dz])  # camera frame
    yaw_rate = _wrap(yaw - yaw_before) / dt
    inv_d = true.nearness(distance)
    textured = (  # the floor of the room / the ground plane is at z = 0
        inv_d
        if geometry.ground_textured
        else true.nearness(distance, camera_z=float(pose[2]), exclude_floor=True, floor_z=0.0)
    )
    maps = {
        "inv_d": inv_d,
        "sin_d": inv_d * geometry.sine,
        "sin_d_tex": textured * geometry.sine,
        "flow": true.flow_magnitude(textured, velocity, yaw_rate),
    }
    translational = true.flow_magnitude(textured, velocity, 0.0)
    rotational = true.flow_magnitude(textured, np.zeros(3), yaw_rate)
    share = (
        float(rotational.mean() / translational.mean()) if translational.mean() > 0 else math.nan
    )
    return maps, share, yaw_rate


class FrameStats:
    """The per-frame comparisons :func:`analyse` reports, frame by frame."""

    def __init__(self):
        self.correlations: dict[str, list[float]] = {key: [] for key, _ in VARIANTS}
        self.correlations["inv_d_nearest"] = []
        self.psi: dict[str, list[float]] = {"emd": [], "inv_d": [], "flow": []}
        self.can_ratio: list[float] = []
        self.can_flow_ratio: list[float] = []
        self.can_emd: list[float] = []
        self.can_true: list[float] = []
        self.rotational_share: list[float] = []  # mean |rotational| / mean |translational| flow
        self.yaw_rates: list[float] = []
        self.comanv_error = 0.0

    def add(self, geometry: Geometry, distance, maps, share, yaw_rate, emd, recorded) -> None:
        """One frame: its true ``maps`` (:func:`true_maps`), the EMD map and the recorded
        COMANV (None where the frame has none)."""
        if math.isfinite(share):
            self.rotational_share.append(share)
        self.yaw_rates.append(yaw_rate)
        m_emd = azimuth_profile(emd)
        profiles = {key: azimuth_profile(value) for key, value in maps.items()}
        for key, profile in profiles.items():
            self.correlations[key].append(pearson(m_emd, profile))
        point = geometry.point
        nearest = (
            profiles["inv_d"]
            if point is geometry.true
            else azimuth_profile(point.nearness(distance))
        )
        self.correlations["inv_d_nearest"].append(pearson(m_emd, nearest))
        controller = geometry.controller
        vector_emd = controller.comanv(emd)
        vector_true = controller.comanv(maps["inv_d"].astype(np.float32))
        vector_flow = controller.comanv(maps["flow"].astype(np.float32))
        if recorded is not None:
            self.comanv_error = max(
                self.comanv_error,
                float(np.max(np.abs(np.asarray(vector_emd) - recorded)))
                / max(1e-12, math.hypot(*vector_emd)),
            )
        for key, vector in (("emd", vector_emd), ("inv_d", vector_true), ("flow", vector_flow)):
            self.psi[key].append(comanv_direction(vector))
        self.can_emd.append(math.hypot(*vector_emd))
        self.can_true.append(math.hypot(*vector_true))
        if self.can_true[-1] > 0:
            self.can_ratio.append(self.can_emd[-1] / self.can_true[-1])
        if math.hypot(*vector_flow) > 0:
            self.can_flow_ratio.append(self.can_emd[-1] / math.hypot(*vector_flow))


def analyse(recording: Path, skip: int, method: str) -> dict:
    """Per-frame comparison of the recorded EMD nearness with the true nearness (module doc)."""
    geometry = geometry_of(recording, method)
    recorded = Recorded(recording)
    times, selected, period = recorded.translation_frames(skip)
    stats = FrameStats()
    descriptions = descriptions_from_recording(recording)
    distance_variable = descriptions["renderer"].outputs["distance"]
    for _, _, t, payload in read_messages(recording, ["/renderer/distance"]):
        if t not in selected or t not in recorded.emd:
            continue
        distance = wire.decode(distance_variable, payload)
        pose, previous = recorded.pose_at(t), recorded.pose_at(t - period)
        maps, share, yaw_rate = true_maps(geometry, distance, pose, previous, period / 1e9)
        stats.add(
            geometry, distance, maps, share, yaw_rate, recorded.emd[t], recorded.comanv.get(t)
        )
    return result_of(recording, geometry, stats, len(times), skip, method)


def result_of(
    recording: Path, geometry: Geometry, stats: FrameStats, frames: int, skip: int, method: str
) -> dict:
    """:func:`analyse`'s result: the run's summary, the medians and quartiles, the eq. 2
    direction's agreement."""
    summary_path = recording.parent / "summary.json"
    summary = json.loads(summary_path.read_text()) if summary_path.is_file() else {}
    yaw_rates = stats.yaw_rates
    result = {
        "recording": str(recording),
        "frequency": geometry.frequency,
        "method": method,
        "ground_textured": geometry.ground_textured,
        "frames_total": frames,
        "frames_used": len(stats.psi["emd"]),
        "skip": skip,
        "outcome": summary.get("outcome"),
        "simulated_time_s": summary.get("simulated_time_s"),
        "comanv_max_rel_error_vs_recorded": stats.comanv_error,
        "correlation": {key: _quartiles(values) for key, values in stats.correlations.items()},
        "can_ratio": _quartiles(stats.can_ratio),
        "can_ratio_flow_counts2_s_per_rad": _quartiles(stats.can_flow_ratio),
        "can_emd": _quartiles(stats.can_emd),
        "can_true_per_m": _quartiles(stats.can_true),
        "comanv_azimuth": geometry.controller.config.comanv_azimuth,
        "rotational_over_translational_flow": _quartiles(stats.rotational_share),
        "yaw_rate_rms_deg_s": math.degrees(math.sqrt(float(np.mean(np.square(yaw_rates)))))
        if yaw_rates
        else math.nan,
    }
    for key in ("inv_d", "flow"):
        a, b = np.asarray(stats.psi["emd"]), np.asarray(stats.psi[key])
        result[f"psi_correlation_{key}"] = pearson(a, b) if a.size > 2 else math.nan
        diffs = [abs(math.degrees(_wrap(x - y))) for x, y in zip(a, b, strict=True)]
        result[f"psi_abs_diff_deg_{key}"] = statistics.median(diffs) if diffs else math.nan
        result[f"psi_range_deg_{key}"] = (
            (float(np.degrees(np.min(b))), float(np.degrees(np.max(b)))) if b.size else None
        )
    return result


def _cell(q: tuple[float, float, float], digits: int = 2) -> str:
    median, low, high = q
    if not math.isfinite(median):
        return "-"
    return f"{median:.{digits}f} [{low:.{digits}f}, {high:.{digits}f}]"


def _ratio_cell(q: tuple[float, float, float]) -> str:
    median, low, high = q
    if not math.isfinite(median):
        return "-"
    return f"{median:.3g} [{low:.3g}, {high:.3g}]"


def table(results: list[dict]) -> list[str]:
    header = (
        ["f [cells/m]", "frames"]
        + [f"r(EMD, {label})" for _, label in VARIANTS]
        + ["r_psi (1/d)", "r_psi (\\|flow\\|)", "CAN_EMD / CAN_1/d", "rot / trans flow"]
        + ["yaw rate RMS"]
    )
    lines = ["| " + " | ".join(header) + " |", "| " + " | ".join("---" for _ in header) + " |"]
    for r in results:
        cells = [f"{r['frequency']:g}", str(r["frames_used"])]
        cells += [_cell(tuple(r["correlation"][key])) for key, _ in VARIANTS]
        for key in ("inv_d", "flow"):
            cells.append(
                f"{r[f'psi_correlation_{key}']:.2f} ({r[f'psi_abs_diff_deg_{key}']:.1f} deg)"
            )
        cells.append(_ratio_cell(tuple(r["can_ratio"])))
        cells.append(_cell(tuple(r["rotational_over_translational_flow"])))
        cells.append(f"{r['yaw_rate_rms_deg_s']:.2f} deg/s")
        lines.append("| " + " | ".join(cells) + " |")
    return lines


LEGEND = """\
Columns: `r(EMD, X)`: Pearson correlation, per frame, between the azimuth profile (mean over
elevation, the eq. 2 input) of the recorded `vision.nearness` (mu_r, eq. 1) and that of the true
map X; median [25 %, 75 %] over the used frames. `1/d`: true nearness of every surface.
`|sin b|/d`: translational-flow-weighted nearness (b = angle from the optical axis = walking
direction; an ideal detector's relative image speed for pure forward translation). `tex`: only
textured surfaces (the untextured floor set to 0). `|flow| tex`: ideal optic-flow magnitude
[rad/s] from the recorded camera translation and yaw rate between frames and the true depth,
textured surfaces only. `r_psi`: correlation over frames of the COMANV direction (eq. 2) from the
EMD map vs from `1/d` / from `|flow| tex`, in brackets the median absolute difference.
`CAN_EMD / CAN_1/d`: per-frame ratio of |COMANV| from the EMD map ((10-bit counts)^2) to
|COMANV| from `1/d` (1/m), median [IQR]. `rot / trans flow`: per frame, the mean ideal
rotational flow magnitude (the camera's yaw rate between frames, |omega x r|) over the mean
translational one (|T - (T.r) r| / d) on the textured surfaces, median [IQR]: how much of the
image motion an ideal detector sees in translation is the gait's yaw. `yaw rate RMS`: of the
camera over those frames. Eq. 2 is evaluated with the recorded run's readings. Frames: translation phase (`vision.phase == 0`) and at
least `skip` frames after each phase switch and after the run start."""


def write_doc(path: Path, lines: list[str], command: str, results: list[dict], args) -> None:
    keep = ""
    if path.is_file():
        text = path.read_text()
        marker = "## Interpretation"
        if marker in text:
            keep = text[text.index(marker) :].rstrip() + "\n"
    if not keep:
        keep = "## Interpretation\n\n(to be written from the table above)\n"
    outcomes = ", ".join(
        f"f = {r['frequency']:g}: {r['outcome']} at {r['simulated_time_s']:.2f} s"
        if r.get("simulated_time_s") is not None
        else f"f = {r['frequency']:g}: {r['outcome']}"
        for r in results
    )
    body = [
        "# EMD nearness vs true nearness, by texture frequency",
        "",
        "What the paper could not show (Meyer et al. 2016 had no ground truth): how well the "
        "EMD array's contrast-weighted nearness follows the true nearness along a closed-loop "
        "run, and how that depends on the texture's spatial frequency. Scene: "
        "`scenarios/single_cylinder.yaml` (head-on approach, g = 1, n0 = 12, untextured floor), "
        f"the first {args.stop_time:g} s of simulated time, seed of the scenario.",
        "",
        "Measured with (`experiments/nearness_vs_true.py`, its docstring has the details; "
        "`--doc` rewrites this page, about 30 s):",
        "",
        "<!-- not run -->",
        "```bash",
        command,
        "```",
        "",
        f"Measured {datetime.date.today().isoformat()}; receptor sampling `--method "
        f"{args.method}`, `--skip {args.skip}`. Runs: {outcomes}.",
        "",
        *lines,
        "",
        LEGEND,
        "",
        keep,
    ]
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(body))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frequencies", default=",".join(f"{f:g}" for f in FREQUENCIES))
    parser.add_argument("--stop-time", type=float, default=12.0, help="simulated s per run")
    parser.add_argument("--skip", type=int, default=10, help="frames skipped after a switch")
    parser.add_argument("--method", choices=("retina", "nearest"), default="retina")
    parser.add_argument("--scenario", type=Path, default=SCENARIO)
    parser.add_argument("--out", type=Path, default=ROOT / "runs" / "nearness_vs_true")
    parser.add_argument("--analyse-only", action="store_true", help="reuse the recordings")
    parser.add_argument(
        "--doc", type=Path, help=f"rewrite this page with the table (e.g. {DOC.relative_to(ROOT)})"
    )
    parser.add_argument("--no-doc", action="store_true", help="(the default: no page written)")
    args = parser.parse_args(argv)
    frequencies = [float(f) for f in args.frequencies.split(",") if f.strip()]
    given = sys.argv[1:] if argv is None else argv
    command = shlex.join([".venv/bin/python", "experiments/nearness_vs_true.py", *given])
    results = []
    for frequency in frequencies:
        run_dir = run_dir_of(args.out, frequency)
        if not args.analyse_only:
            run(args.scenario, run_dir, frequency, args.stop_time)
        start = time.monotonic()
        result = analyse(run_dir / "recording.mcap", args.skip, args.method)
        result["analysis_wall_s"] = round(time.monotonic() - start, 1)
        results.append(result)
        print(
            f"f = {frequency:g}: {result['frames_used']} of {result['frames_total']} frames, "
            f"CAN_EMD median {result['can_emd'][0]:.3g}, r(EMD, 1/d nearest pixel) median "
            f"{result['correlation']['inv_d_nearest'][0]:.2f}, COMANV vs recorded max rel. error "
            f"{result['comanv_max_rel_error_vs_recorded']:.1e} "
            f"[analysis {result['analysis_wall_s']} s]",
            flush=True,
        )
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "results.json").write_text(json.dumps(results, indent=2))
    lines = table(results)
    if args.doc is not None and not args.no_doc:  # a committed page only when asked
        write_doc(args.doc, lines, command, results, args)
    print()
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
