"""Fit the vehicle model's parameters (planner.control.dynamics) to logged driving, and score it open loop.

The fit is multiple shooting: every short segment of an episode (e.g. 5 rows = 1 s) starts from
its measured state and is integrated under the logged commands, with the measured pitch held as
the slope over each step; residuals are the speed, position and yaw differences at every step.
Chosen parameters (by default the resistance and motor terms and C2) get their own value per
surface, picked by the row's surface label at the start of each step; obstacle-labelled rows (the
surface is hidden under the label) use the global set. Rows after a collision, jump/airborne rows
and stretches where the car is stuck never enter a segment.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares

from dataset_format import manifest_path
from offroad_types import EVENT_CLASSES
from planner.control.dynamics import PARAMETERS, VehicleParams, rk4_step
from planner.learning.shards import MISSING_EVENT, Episode, load_dataset
from planner.learning.splits import split_episodes

SURFACES = ("road", "grass", "mud", "wet_leaves", "waterhole")
NEAR_OBSTACLE = "near_obstacle"  # group of segments starting on an obstacle-labelled row (global parameters)
GROUPS = (*SURFACES, NEAR_OBSTACLE)
LOSSES = ("linear", "soft_l1", "huber", "cauchy")
_JUMP = EVENT_CLASSES.index("jump")
_SURFACE_OF_EVENT = np.array([SURFACES.index(c) if c in SURFACES else -1 for c in EVENT_CLASSES])
_POSITIVE = ("C2", "Cm1")  # VehicleParams refuses zero for these
STALL_SPEED_MPS = 0.1  # below this speed under throttle the car is not moving ...
STALL_THROTTLE = 0.3
STALL_ROWS = 5  # ... and for this many rows (1 s) it is stuck (wedged in a bowl or on an obstacle)
DIVERGED = 1e6  # residual bound: a model rollout that ran away gets this, not inf or NaN
MIN_SURFACE_STEPS = 100  # segment steps a surface needs in the fit data to get its own values


@dataclass(frozen=True)
class Track:
    """One episode as the fit sees it: measured states, commands, surface per row, rows usable."""

    states: np.ndarray  # float64 (T, 5): X, Y, psi (unwrapped), V, phi (pitch)
    controls: np.ndarray  # float64 (T, 2): steer, throttle applied from row t to t + 1
    surface: np.ndarray  # int (T,): index into SURFACES, -1 where the global parameters apply
    usable: np.ndarray  # bool (T,): row may be part of a segment
    episode: int


@dataclass(frozen=True)
class Segments:
    """Open-loop segments of `steps` steps cut from tracks (N segments)."""

    states: np.ndarray  # (N, steps + 1, 5) measured states along the segment
    controls: np.ndarray  # (N, steps, 2)
    surface: np.ndarray  # (N, steps) surface index of each step's start row, -1 = global
    episode: np.ndarray  # (N,) episode the segment comes from

    @property
    def steps(self) -> int:
        """Steps per segment."""
        return int(self.controls.shape[1])

    def take(self, index: np.ndarray) -> Segments:
        """The segments at `index` (an index array or boolean mask)."""
        return Segments(self.states[index], self.controls[index], self.surface[index], self.episode[index])

    def __len__(self) -> int:
        return int(self.states.shape[0])


@dataclass(frozen=True)
class ResidualScales:
    """Residuals are divided by these, so one unit of each weighs the same in the cost."""

    speed_mps: float = 0.1
    position_m: float = 0.1
    yaw_rad: float = 0.05

    def __post_init__(self) -> None:
        """Refuse non-positive scales by name."""
        for key in ("speed_mps", "position_m", "yaw_rad"):
            value = getattr(self, key)
            if not isinstance(value, (int, float)) or not value > 0:
                raise ValueError(f"residual_scale.{key}: must be a positive number, got {value!r}")


@dataclass(frozen=True)
class IdentifySettings:
    """What `identify` fits to and how; every value is checked on construction (ValueError names the key)."""

    data_dir: str
    episodes: int | None = None  # seeded random subset of this many episodes; None = all
    seed: int = 0  # subset and fit/check split
    check_fraction: float = 0.25  # share of the episodes held out for the metrics
    segment_steps: int = 5  # open-loop steps per fitted segment
    surfaces: tuple[str, ...] = SURFACES  # surfaces that get their own values of ...
    per_surface: tuple[str, ...] = ("Cr0", "Cr2", "Cm1", "C2")  # ... these parameters
    horizons_s: tuple[float, ...] = (1.0, 3.0)  # open-loop horizons of the metrics
    scales: ResidualScales = ResidualScales()
    loss: str = "soft_l1"  # scipy least_squares loss; robust ones damp bumps and unlabelled contacts
    max_nfev: int = 100  # solver evaluations per stage

    def __post_init__(self) -> None:
        """Refuse bad values with one line naming the key."""
        if not isinstance(self.data_dir, str) or not self.data_dir.strip():
            raise ValueError("data_dir: required, e.g. data_dir=data/synth160k")
        if self.episodes is not None and not _positive_int(self.episodes):
            raise ValueError(f"episodes: must be a positive integer or null (all), got {self.episodes!r}")
        if not isinstance(self.seed, int) or isinstance(self.seed, bool):
            raise ValueError(f"seed: must be an integer, got {self.seed!r}")
        if not isinstance(self.check_fraction, (int, float)) or not 0 < self.check_fraction < 1:
            raise ValueError(
                f"check_fraction: must be between 0 and 1 (exclusive), got {self.check_fraction!r}"
            )
        for key in ("segment_steps", "max_nfev"):
            if not _positive_int(getattr(self, key)):
                raise ValueError(f"{key}: must be a positive integer, got {getattr(self, key)!r}")
        check_choice("surfaces", self.surfaces, SURFACES)
        check_choice("per_surface", self.per_surface, PARAMETERS)
        horizons = self.horizons_s
        if (
            not isinstance(horizons, (tuple, list))
            or not horizons
            or not all(isinstance(h, (int, float)) and h > 0 for h in horizons)
        ):
            raise ValueError(
                f"horizons_s: must be a non-empty list of positive seconds, got {self.horizons_s!r}"
            )
        if self.loss not in LOSSES:
            raise ValueError(f"loss: must be one of {list(LOSSES)}, got {self.loss!r}")


def _positive_int(value: object) -> bool:
    """An int (not a bool) above zero."""
    return isinstance(value, int) and not isinstance(value, bool) and value > 0


@dataclass(frozen=True)
class Fit:
    """Fitted global parameters, per-surface parameter sets (overrides applied), and the solver's outcome."""

    params: VehicleParams
    surfaces: dict[str, VehicleParams]
    per_surface: tuple[str, ...]
    too_little_data: tuple[
        str, ...
    ]  # listed surfaces left to the global set: under MIN_SURFACE_STEPS in the data
    cost: float  # final solver cost, 0.5 * sum of robust-loss residuals
    evaluations: int  # residual evaluations over all stages
    message: str

    def overrides(self) -> dict[str, dict[str, float]]:
        """Per surface, only the overridden parameters (the `surfaces:` mapping of a dynamics file)."""
        return {name: {key: getattr(p, key) for key in self.per_surface} for name, p in self.surfaces.items()}


def track_from_episode(episode: Episode) -> Track:
    """States, commands and usable rows of one logged episode.

    Unusable: the first collision row and every row after it, jump-labelled rows (mound contact
    or airborne during the step ending there), and stalls: STALL_ROWS or more rows in a row below
    STALL_SPEED_MPS at throttle >= STALL_THROTTLE (a contact the model has no force for).
    Obstacle-labelled rows, and rows without an event label (a recorded run's), use the global set;
    a row without a collision label is not a collision.
    """
    pose = episode.pose.astype(np.float64)
    states = np.stack(
        [pose[:, 0], pose[:, 1], np.unwrap(pose[:, 2]), episode.speed.astype(np.float64), pose[:, 4]], 1
    )
    usable = (episode.event != _JUMP) & ~_stalled(states[:, 3], episode.actions[:, 1])
    hits = np.flatnonzero(episode.collision == 1)
    if hits.size:
        usable[hits[0] :] = False
    labelled = episode.event != MISSING_EVENT
    surface = np.where(labelled, _SURFACE_OF_EVENT[np.where(labelled, episode.event, 0)], -1)
    return Track(
        states=states,
        controls=episode.actions.astype(np.float64),
        surface=surface,
        usable=usable,
        episode=episode.index,
    )


def _stalled(speed: np.ndarray, throttle: np.ndarray) -> np.ndarray:
    """Rows inside a run of at least STALL_ROWS rows without motion under throttle."""
    slow = ((np.abs(speed) < STALL_SPEED_MPS) & (throttle >= STALL_THROTTLE)).astype(int)
    if slow.size < STALL_ROWS:
        return np.zeros(slow.size, bool)
    starts = np.convolve(slow, np.ones(STALL_ROWS, int), "valid") == STALL_ROWS
    return np.convolve(starts.astype(int), np.ones(STALL_ROWS, int), "full")[: slow.size] > 0


def cut_segments(tracks: Sequence[Track], steps: int) -> Segments:
    """Every segment of `steps` steps (steps + 1 rows) whose rows are all usable, one per start row."""
    if not isinstance(steps, int) or steps < 1:
        raise ValueError(f"segment steps must be a positive integer, got {steps!r}")
    parts = []
    for track in tracks:
        rows = len(track.usable)
        if rows <= steps:
            continue
        run = np.convolve(
            track.usable.astype(int), np.ones(steps + 1, dtype=int), "valid"
        )  # usable rows per window
        starts = np.flatnonzero(run == steps + 1)
        if starts.size:
            window = starts[:, None] + np.arange(steps + 1)
            parts.append(
                (
                    track.states[window],
                    track.controls[window[:, :-1]],
                    track.surface[window[:, :-1]],
                    np.full(starts.size, track.episode),
                )
            )
    if not parts:
        return Segments(
            np.zeros((0, steps + 1, 5)), np.zeros((0, steps, 2)), np.zeros((0, steps), int), np.zeros(0, int)
        )
    return Segments(*(np.concatenate(p) for p in zip(*parts)))


def parameter_table(params: VehicleParams, surfaces: dict[str, VehicleParams]) -> np.ndarray:
    """Parameter vectors (len(SURFACES) + 1, 6) by surface index; the last row (index -1) is the global set."""
    table = np.tile(params.vector(), (len(SURFACES) + 1, 1))
    for name, p in surfaces.items():
        table[SURFACES.index(name)] = p.vector()
    return table


def predict(
    segments: Segments, params: VehicleParams, surfaces: dict[str, VehicleParams], dt: float
) -> np.ndarray:
    """Open-loop model states (N, steps + 1, 5) from each segment's measured start, measured pitch per step."""
    return _integrate(segments, parameter_table(params, surfaces)[segments.surface], params, dt)


def _integrate(segments: Segments, theta: np.ndarray, constants: VehicleParams, dt: float) -> np.ndarray:
    """RK4 over the segments with a parameter vector per step, theta (N, steps, 6)."""
    x = segments.states[:, 0].copy()
    out = [x]
    for t in range(segments.steps):
        x = x.copy()
        x[:, 4] = segments.states[:, t, 4]  # the slope of this step is the pitch measured at its start
        with np.errstate(over="ignore", invalid="ignore"):  # a runaway rollout is reported, not warned about
            x = rk4_step(x, segments.controls[:, t], theta[:, t], dt, constants)
        out.append(x)
    return np.stack(out, 1)


def residuals(segments: Segments, prediction: np.ndarray, scales: ResidualScales) -> np.ndarray:
    """Scaled speed, position (x, y) and yaw differences at steps 1..steps, flat; a runaway gives +-DIVERGED."""
    diff = prediction[:, 1:] - segments.states[:, 1:]
    with np.errstate(invalid="ignore"):
        yaw = (diff[..., 2] + math.pi) % (2 * math.pi) - math.pi
    r = np.concatenate(
        [
            (diff[..., 3] / scales.speed_mps).ravel(),
            (diff[..., 0] / scales.position_m).ravel(),
            (diff[..., 1] / scales.position_m).ravel(),
            (yaw / scales.yaw_rad).ravel(),
        ]
    )
    return np.clip(np.nan_to_num(r, nan=DIVERGED), -DIVERGED, DIVERGED)


def fit_parameters(
    segments: Segments,
    initial: VehicleParams,
    dt: float,
    surfaces: Sequence[str] = (),
    per_surface: Sequence[str] = ("Cr0", "Cr2"),
    scales: ResidualScales = ResidualScales(),
    loss: str = "soft_l1",
    max_nfev: int = 200,
    on_iteration: Callable[[float], None] | None = None,
) -> Fit:
    """Least-squares fit of the global set and, for each of `surfaces`, its own `per_surface` values.

    A listed surface with under MIN_SURFACE_STEPS segment steps gets no values of its own (they
    would be guesses). Stages: (1) one set for every segment (the starting point); (2) jointly the
    global set and the per-surface values, the global set serving rows of unlisted surfaces and
    obstacle-labelled rows;
    (3) when every surface with data has its own values, the global `per_surface` values (held
    at stage 1 through stage 2) are refit on all segments with the global set on every row, so it
    is the surface-blind model that rows of unknown surface get.
    `on_iteration` gets the cost after each solver iteration.
    """
    surfaces, per_surface = tuple(surfaces), tuple(per_surface)
    check_choice("surfaces", surfaces, SURFACES)
    check_choice("per_surface", per_surface, PARAMETERS)
    if loss not in LOSSES:
        raise ValueError(f"loss: must be one of {list(LOSSES)}, got {loss!r}")
    if len(segments) == 0:
        raise ValueError(
            "no usable segments to fit (every row is after a collision, a jump or a stall, "
            "or the episodes are too short)"
        )
    steps = {name: int((segments.surface == i).sum()) for i, name in enumerate(SURFACES)}
    sparse = tuple(name for name in surfaces if steps[name] < MIN_SURFACE_STEPS)
    surfaces = tuple(name for name in surfaces if name not in sparse)
    # when no surface with data is left to the global set, it serves only rows of unknown surface: stage 3
    blind_global = all(name in surfaces for name in SURFACES if steps[name] >= MIN_SURFACE_STEPS)
    if not (surfaces and per_surface):
        surfaces, per_surface = (), ()
    columns = [PARAMETERS.index(k) for k in per_surface]
    rows = [SURFACES.index(name) for name in surfaces]
    size = len(PARAMETERS)

    def table_of(x: np.ndarray) -> np.ndarray:
        """Parameter vector per surface index (len(SURFACES) + 1, 6); the last row (-1) is the global set."""
        table = np.tile(x[:size], (len(SURFACES) + 1, 1))
        table[np.ix_(rows, columns)] = x[size:].reshape(len(rows), len(columns))
        return table

    def fun(x: np.ndarray) -> np.ndarray:
        return residuals(segments, _integrate(segments, table_of(x)[segments.surface], initial, dt), scales)

    callback = (
        (lambda intermediate_result: on_iteration(float(intermediate_result.cost))) if on_iteration else None
    )
    lower = np.array([1e-3 if k in _POSITIVE else 0.0 for k in PARAMETERS])
    lower = np.concatenate([lower, np.tile(lower[columns], len(rows))])

    def everywhere(x: np.ndarray) -> np.ndarray:
        """The global parameters with the row columns copied to every row."""
        return np.concatenate([x[:size], np.tile(x[columns], len(rows))])

    results = []

    def solve(f: Callable[[np.ndarray], np.ndarray], x: np.ndarray, free: np.ndarray) -> np.ndarray:
        """x with its `free` entries fitted (the rest held)."""

        def with_free(y: np.ndarray) -> np.ndarray:
            z = x.copy()
            z[free] = y
            return z

        results.append(
            least_squares(
                lambda y: f(with_free(y)),
                x[free],
                bounds=(lower[free], np.inf),
                loss=loss,
                x_scale="jac",
                max_nfev=max_nfev,
                callback=callback,
            )
        )
        return with_free(results[-1].x)

    def blind_fun(x: np.ndarray) -> np.ndarray:
        return fun(everywhere(x))

    glob, blind_columns = np.arange(size), np.array(columns, int)
    x = everywhere(solve(blind_fun, everywhere(initial.vector()), glob))
    if rows:
        x = solve(fun, x, np.setdiff1d(np.arange(x.size), blind_columns if blind_global else []))
        if blind_global:
            x = solve(blind_fun, x, blind_columns)
    table = table_of(x)
    return Fit(
        params=initial.with_vector(table[-1]),
        surfaces={name: initial.with_vector(table[row]) for name, row in zip(surfaces, rows)},
        per_surface=per_surface,
        too_little_data=sparse,
        cost=float(results[-1].cost),
        evaluations=sum(int(r.nfev) for r in results),
        message=" / ".join(str(r.message) for r in results),
    )


def check_choice(key: str, values: Sequence[str], known: Sequence[str]) -> None:
    """ValueError naming `key` when a value is not one of `known` or repeats."""
    if isinstance(values, str):
        raise ValueError(f"{key}: must be a list of names, got the string {values!r}")
    unknown = [v for v in values if v not in known]
    if unknown:
        raise ValueError(f"{key}: unknown {unknown}; known: {list(known)}")
    if len(set(values)) != len(values):
        raise ValueError(f"{key}: lists a name twice: {list(values)}")


def open_loop_errors(segments: Segments, prediction: np.ndarray) -> dict[str, dict]:
    """Model-vs-measurement errors per group (surface of the start row, `near_obstacle`) and `overall`.

    speed_rel: mean |V_model - V| / mean V over steps 1..steps; speed_rms_mps over the same;
    position_m: mean position error at the last step; speed_rel_by_step: speed_rel per step;
    diverged: segments whose model rollout ran away (not finite), left out of the means.
    """
    finite = np.isfinite(prediction).all(axis=(1, 2))
    groups = {"overall": np.ones(len(segments), bool)}
    groups.update({name: segments.surface[:, 0] == i for i, name in enumerate(SURFACES)})
    groups[NEAR_OBSTACLE] = segments.surface[:, 0] == -1
    out = {}
    for name, group in groups.items():
        mask = group & finite
        if not mask.any():
            continue
        dv = np.abs(prediction[mask, 1:, 3] - segments.states[mask, 1:, 3])
        v = np.abs(segments.states[mask, 1:, 3])
        dp = np.linalg.norm(prediction[mask, -1, :2] - segments.states[mask, -1, :2], axis=-1)
        out[name] = {
            "segments": int(mask.sum()),
            "diverged": int((group & ~finite).sum()),
            "speed_rel": float(dv.mean() / max(v.mean(), 1e-9)),
            "speed_rms_mps": float(np.sqrt((dv**2).mean())),
            "position_m": float(dp.mean()),
            "speed_rel_by_step": (dv.mean(0) / np.maximum(v.mean(0), 1e-9)).round(5).tolist(),
        }
    return out


@dataclass(frozen=True)
class Identification:
    """Outcome of `identify`: the fit, the episodes used, and open-loop errors on the held-out ones."""

    fit: Fit
    initial: VehicleParams
    dt: float
    fit_episodes: tuple[int, ...]
    check_episodes: tuple[int, ...]
    fit_segments: int
    dataset: dict  # what identifies the data: episode count, collection seed, world, fingerprint, complete
    metrics: dict[str, dict[str, dict[str, dict]]]  # model -> horizon ("1s") -> group -> errors
    check: dict[str, Segments]  # horizon -> the held-out segments scored


MODELS = ("initial", "fitted_global", "fitted")  # paper parameters; fit without and with surface overrides


def identify(
    settings: IdentifySettings,
    initial: VehicleParams = VehicleParams(),
    on_iteration: Callable[[float], None] | None = None,
) -> Identification:
    """Load the data, split episodes into fit and check sets, fit, and score every model on the check set."""
    data = load_dataset(settings.data_dir)
    dt = data.manifest.get("dt")
    if not isinstance(dt, (int, float)) or not dt > 0:
        raise ValueError(
            f"data_dir: {manifest_path(data.root)} has no positive 'dt' (row period), got {dt!r}"
        )
    steps = {}
    for h in settings.horizons_s:
        if abs(h / dt - round(h / dt)) > 1e-6:
            raise ValueError(f"horizons_s: {h} s is not a whole number of {dt}-s rows")
        steps[f"{h:g}s"] = int(round(h / dt))
    episodes = data.episodes
    if settings.episodes is not None and settings.episodes < len(episodes):
        pick = np.sort(
            np.random.default_rng(settings.seed).choice(len(episodes), settings.episodes, replace=False)
        )
        episodes = tuple(episodes[i] for i in pick)
    split = split_episodes(episodes, "episode", 0.0, settings.check_fraction, settings.seed)
    if not split["test"] or not split["train"]:
        raise ValueError(
            f"check_fraction: {settings.check_fraction} of {len(episodes)} episodes leaves "
            f"{len(split['train'])} to fit and {len(split['test'])} to check; both need one"
        )
    tracks = {ep.index: track_from_episode(ep) for ep in episodes}
    fit_segments = cut_segments([tracks[i] for i in split["train"]], settings.segment_steps)
    fit = fit_parameters(
        fit_segments,
        initial,
        dt,
        settings.surfaces,
        settings.per_surface,
        settings.scales,
        settings.loss,
        settings.max_nfev,
        on_iteration,
    )
    dataset = {
        "episodes": len(data.episodes),
        **{k: data.manifest.get(k) for k in ("seed", "world", "fingerprint", "complete")},
    }
    models = {
        "initial": (initial, {}),
        "fitted_global": (fit.params, {}),
        "fitted": (fit.params, fit.surfaces),
    }
    check = {label: cut_segments([tracks[i] for i in split["test"]], n) for label, n in steps.items()}
    metrics = {
        name: {
            label: open_loop_errors(seg, predict(seg, *models[name], dt)) if len(seg) else {}
            for label, seg in check.items()
        }
        for name in MODELS
    }
    return Identification(
        fit=fit,
        initial=initial,
        dt=float(dt),
        fit_episodes=tuple(split["train"]),
        check_episodes=tuple(split["test"]),
        fit_segments=len(fit_segments),
        dataset=dataset,
        metrics=metrics,
        check=check,
    )
