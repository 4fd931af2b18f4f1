"""The conformance battery a plant author runs (``lim-core plant --check``, or
:func:`check_plant` in the plant's own tests), as scikit-learn's ``check_estimator`` and
Gymnasium's ``check_env`` do for theirs.

Each check simulates the plant with a plain fixed-step RK4 of its own (through
:meth:`~lim.core.plant.Plant.prepare_commands` and
:meth:`~lim.core.plant.Plant.derivatives`, as the generic simulator does) and reports what it
measured and, when it fails, what to change. The checks, in order:

``declaration``
    names, limits, operating point, one evaluation (:func:`check_declaration`).
``steady``
    the derivatives at the operating point: states other than the pose at rest, the pose
    moving along the track at the declared speed ``u0``.
``drift``
    a run of ``drift_s`` (600 s) at the operating point stays on the reference.
``stable``
    the linearisation at the operating point: astatic in the pose, stable in the rest (the
    state an unstable mode lives in is named).
``heading_unit``
    the heading deviation is declared in degrees, the unit lim computes it in.
``heading_continuity``
    ``pose()``'s heading, in steps of each input both ways, moves continuously or wraps by
    whole turns (both are accepted).
``bands``
    each input has a finite band to design in, and the plant works with each band off
    (``--band INPUT=off``).
``step``
    the declared ``dt_s`` gives the deviations of its half step to 1 %.
``determinism``
    the same commands twice give the same states, bit for bit.
``vectorised``
    a batch of trials gives what each trial gives alone.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from lim.core.base.errors import BadInput
from lim.core.plant.derived import deviations_of, simulate_rk4
from lim.core.plant.interface import Plant
from lim.core.plant.loading import check_declaration, heading_unit_problem, what_it_did

DRIFT_S = 600.0
"""Length [s] of the run at the operating point that must not drift."""

STEP_RUN_S = 100.0
"""Length [s] of the step runs (heading continuity, step size)."""

STEP_TOLERANCE = 0.01
"""Largest difference between the deviations at ``dt_s`` and at ``dt_s / 2``, as a fraction
of their range."""


@dataclass(frozen=True)
class CheckResult:
    """One check of the battery: its name, whether it passed, what was measured (or what is
    wrong) and, when it failed, what to change."""

    check: str
    passed: bool
    detail: str
    fix: str = ""


@dataclass(frozen=True)
class ConformanceReport:
    """The battery's results for one plant."""

    plant: str
    results: tuple[CheckResult, ...]

    @property
    def passed(self) -> bool:
        return all(r.passed for r in self.results)

    @property
    def failures(self) -> tuple[CheckResult, ...]:
        return tuple(r for r in self.results if not r.passed)

    def to_dict(self) -> dict:
        return {"plant": self.plant, "passed": self.passed,
                "results": [asdict(r) for r in self.results]}

    def summary(self) -> str:
        """The failures in one line: ``check: detail; fix`` joined by `` | ``."""
        return " | ".join(f"{r.check}: {r.detail}" + (f"; {r.fix}" if r.fix else "")
                          for r in self.failures)


def check_plant(plant: Plant, raise_on_failure: bool = True,
                drift_s: float = DRIFT_S) -> ConformanceReport:
    """Run the conformance battery (module docstring) on ``plant``.

    Parameters
    ----------
    plant : Plant
    raise_on_failure : bool
        Raise :class:`BadInput` naming every failure (for a plant's own tests); else return
        the report whatever it holds.
    drift_s : float
        Length [s] of the run at the operating point.

    Returns
    -------
    ConformanceReport

    Raises
    ------
    BadInput
        ``raise_on_failure`` and a check failed (``param`` ``plant``, each failure with what
        to change).

    Examples
    --------
    >>> from lim.core.plant import check_plant, load_plant
    >>> report = check_plant(load_plant("robot"), drift_s=60.0)
    >>> report.passed, [r.check for r in report.results][:3]
    (True, ['declaration', 'steady', 'drift'])
    """
    label = repr(getattr(plant, "name", "?"))
    try:
        check_declaration(plant, heading_unit=False)  # reported as a check of its own
    except BadInput as exc:
        results: tuple[CheckResult, ...] = (CheckResult("declaration", False, exc.message,
                                                        "fix the declaration first"),)
    else:
        results = (CheckResult("declaration", True, "names, limits, operating point"),
                   *(_guarded(name, check, plant, drift_s) for name, check in _CHECKS))
    report = ConformanceReport(str(getattr(plant, "name", "?")), results)
    if raise_on_failure and not report.passed:
        raise BadInput(f"{label}: {len(report.failures)} of {len(results)} checks failed: "
                       f"{report.summary()}", param="plant", value=report.plant)
    return report


def _guarded(name: str, check, plant: Plant, drift_s: float) -> CheckResult:
    """One check; the plant's own code raising in it is that check's failure."""
    try:
        return check(plant, drift_s)
    except BadInput as exc:
        return CheckResult(name, False, str(exc))
    except Exception as exc:  # noqa: BLE001 - user code misbehaving while checked
        return CheckResult(name, False, f"the plant {what_it_did(exc)}")


# -- simulation -----------------------------------------------------------------------------

def _held(plant: Plant, duration_s: float, dt_s: float, n: int = 1) -> np.ndarray:
    """Commands (n, K, m) holding the operating point."""
    k_steps = max(1, int(round(duration_s / dt_s)))
    return np.tile(plant.operating_inputs(), (n, k_steps, 1))


def _steps(plant: Plant, duration_s: float, dt_s: float) -> np.ndarray:
    """Commands (2m, K, m): a step of each input up, then down, by a quarter of the room
    its band leaves on that side."""
    info = plant.info()
    base = _held(plant, duration_s, dt_s, 2 * len(info.inputs))
    for i, inp in enumerate(info.inputs):
        lo, hi = inp.design_band
        for j, room in enumerate((hi - inp.operating, lo - inp.operating)):
            if math.isfinite(room):
                base[2 * i + j, :, i] += 0.25 * room
    return base


def _pose_states(plant: Plant) -> list[int]:
    """Indices of the states the pose reads (a change of them moves ``pose()``)."""
    s0 = np.asarray(plant.initial_state(), dtype=float)
    p0 = np.array(plant.pose(s0[None]), dtype=float).ravel()
    found = []
    for i in range(s0.size):
        s = s0.copy()
        s[i] += 1e-3 * max(1.0, abs(s0[i]))
        if not np.allclose(np.array(plant.pose(s[None]), dtype=float).ravel(), p0,
                           rtol=0.0, atol=0.0):
            found.append(i)
    return found


# -- the checks -----------------------------------------------------------------------------

def _check_steady(plant: Plant, drift_s: float) -> CheckResult:
    s0 = np.asarray(plant.initial_state(), dtype=float)
    d = np.asarray(plant.derivatives(s0[None], plant.operating_inputs()[None]), float)[0]
    names = [v.name for v in plant.states]
    pose = _pose_states(plant)
    for i in (i for i in range(s0.size) if i not in pose):
        if abs(d[i]) > 1e-6 * max(1.0, abs(s0[i])):
            return CheckResult("steady", False,
                               f"state {names[i]!r} changes at {d[i]:.3g} per s at the "
                               "operating point (initial_state() is not steady)",
                               "make initial_state() the steady state of the operating "
                               "point's inputs, or move the operating point")
    u0 = float(plant.operating_point.speed_mps)
    dt = 1e-3
    s = simulate_rk4(plant, _held(plant, dt, dt), dt)
    rate = (deviations_of(plant, s, dt)[0, -1]) / dt
    speed = u0 + rate[0]
    if abs(rate[0]) > 1e-3 * max(abs(u0), 0.01) or abs(rate[1]) > 1e-3 * max(abs(u0), 0.01):
        return CheckResult("steady", False,
                           f"at the operating point the plant moves at {speed:.6g} along "
                           f"and {rate[1]:.3g} across the track per s, but declares u0 = "
                           f"{u0:.6g}",
                           f"set OperatingPoint(speed_mps={speed:.6g}) (the steady speed)")
    if abs(rate[2]) > 1e-4:
        return CheckResult("steady", False,
                           f"the heading turns at {rate[2]:.3g} deg/s at the operating point",
                           "choose inputs that hold a straight course at the operating point")
    return CheckResult("steady", True, f"derivatives at rest, moving at u0 = {u0:.6g}")


def _check_drift(plant: Plant, drift_s: float) -> CheckResult:
    dt = float(plant.info().dt_s)
    dev = deviations_of(plant, simulate_rk4(plant, _held(plant, drift_s, dt), dt), dt)[0]
    u0 = abs(float(plant.operating_point.speed_mps))
    tol_pos = max(1e-3 * u0 * drift_s, 1e-3)
    worst = np.max(np.abs(dev), axis=0)
    units = plant.info().output_units
    names = plant.info().output_names
    for k, tol in enumerate((tol_pos, tol_pos, 0.1)):
        if not worst[k] <= tol:  # NaN fails too
            return CheckResult("drift", False,
                               f"{names[k]} drifts to {worst[k]:.4g} {units[k]} in "
                               f"{drift_s:g} s at the operating point (tolerance {tol:.3g})",
                               "make the operating point steady: the declared speed the "
                               "plant's own, initial_state() its steady state")
    return CheckResult("drift", True, f"within {worst[0]:.2g}, {worst[1]:.2g}, "
                                      f"{worst[2]:.2g} after {drift_s:g} s")


def _jacobian(plant: Plant) -> np.ndarray:
    s0 = np.asarray(plant.initial_state(), dtype=float)
    u = plant.operating_inputs()[None]
    n = s0.size
    a = np.empty((n, n))
    for i in range(n):
        h = 1e-6 * max(1.0, abs(s0[i]))
        up, dn = s0.copy(), s0.copy()
        up[i] += h
        dn[i] -= h
        a[:, i] = (np.asarray(plant.derivatives(up[None], u), float)[0]
                   - np.asarray(plant.derivatives(dn[None], u), float)[0]) / (2 * h)
    return a


def _check_stable(plant: Plant, drift_s: float) -> CheckResult:
    a = _jacobian(plant)
    if not np.all(np.isfinite(a)):
        return CheckResult("stable", False, "the linearisation at the operating point is "
                                            "not finite", "check derivatives() near it")
    eig, vec = np.linalg.eig(a)
    scale = max(1.0, float(np.max(np.abs(eig))))
    k = int(np.argmax(eig.real))
    if eig[k].real <= 1e-6 * scale:
        return CheckResult("stable", True, f"slowest mode {_slowest(eig):.3g} 1/s, "
                                           "integrators in the pose")
    names = [v.name for v in plant.states]
    pose = _pose_states(plant)
    weight = np.abs(vec[:, k])
    weight[pose] = 0.0 if len(pose) < len(names) else weight[pose]
    state = names[int(np.argmax(weight))]
    return CheckResult("stable", False,
                       f"unstable at the operating point: a mode grows at "
                       f"{eig[k].real:.3g} 1/s (doubling in {math.log(2) / eig[k].real:.3g} "
                       f"s), mostly in state {state!r}",
                       "lim identifies astatic plants stable apart from their pose: check "
                       f"the sign of the damping acting on {state!r}, or close a loop inside "
                       "the plant")


def _slowest(eig: np.ndarray) -> float:
    moving = eig.real[np.abs(eig) > 1e-9]
    return float(np.max(moving)) if moving.size else 0.0


def _check_heading_unit(plant: Plant, drift_s: float) -> CheckResult:
    problem = heading_unit_problem(plant)
    if problem is None:
        return CheckResult("heading_unit", True, f"{plant.outputs[2].name} in deg")
    what, _, fix = problem.rpartition(": ")
    return CheckResult("heading_unit", False, what,
                       f"{fix} and give limits, bands and criteria of it in degrees")


def _check_heading_continuity(plant: Plant, drift_s: float) -> CheckResult:
    dt = float(plant.info().dt_s)
    states = simulate_rk4(plant, _steps(plant, STEP_RUN_S, dt), dt)
    psi = np.asarray(plant.pose(states)[2], dtype=float)
    jumps = np.diff(psi, axis=-1)
    turns = np.round(jumps / (2 * math.pi))
    odd = np.abs(jumps) > 0.5 * math.pi
    bad = odd & (np.abs(jumps - 2 * math.pi * turns) > 0.5 * math.pi)  # after whole turns
    if np.any(bad):
        trial, step = (int(v[0]) for v in np.nonzero(bad))
        return CheckResult("heading_continuity", False,
                           f"pose()'s heading jumps by {jumps[trial, step]:.4g} rad at t = "
                           f"{(step + 1) * dt:g} s of a step run, not by whole turns",
                           "return psi in radians, continuous or wrapped by 2 pi "
                           "(e.g. psi % (2 * pi)); lim unwraps it")
    wrapped = "wrapped by whole turns" if np.any(odd) else "continuous"
    return CheckResult("heading_continuity", True, f"heading {wrapped} in the step runs")


def _check_bands(plant: Plant, drift_s: float) -> CheckResult:
    info = plant.info()
    for inp in info.inputs:
        lo, hi = inp.design_band
        if not (math.isfinite(lo) and math.isfinite(hi)):
            return CheckResult("bands", False,
                               f"input {inp.name!r} has no band and infinite actuator "
                               "limits: no design can choose its commands",
                               f"declare input_bands[{inp.name!r}] = (low, high) in "
                               f"{inp.unit or 'its unit'}, or finite actuator limits")
    for inp in info.inputs:
        try:
            off = plant.with_bands({inp.name: None})
            off.info()
            off.describe()
            steady = getattr(off, "steady_speeds", None)
            if callable(steady):
                steady()
        except Exception as exc:  # noqa: BLE001 - the plant's own code, reported
            return CheckResult("bands", False,
                               f"with the band of {inp.name!r} off (no band: the actuator "
                               f"limits) the plant {what_it_did(exc)}",
                               "read a band as info().input(name).design_band (the band, "
                               "else the limits), never input_bands[name]")
    return CheckResult("bands", True, "finite bands; each band can be turned off")


def _check_step(plant: Plant, drift_s: float) -> CheckResult:
    dt = float(plant.info().dt_s)
    coarse = deviations_of(plant, simulate_rk4(plant, _steps(plant, STEP_RUN_S, dt), dt), dt)
    fine = deviations_of(plant, simulate_rk4(plant, _steps(plant, STEP_RUN_S, dt / 2), dt / 2),
                       dt / 2)[:, ::2]
    span = np.maximum(np.ptp(fine, axis=1), 1e-9)
    error = float(np.max(np.abs(coarse - fine).max(axis=1) / span))
    if not error <= STEP_TOLERANCE:
        return CheckResult("step", False,
                           f"at dt_s = {dt:g} s the step runs' deviations differ by "
                           f"{100 * error:.3g} % of their range from those at {dt / 2:g} s",
                           "declare a smaller dt_s (the class attribute)")
    return CheckResult("step", True, f"dt_s = {dt:g} s within {100 * error:.2g} % of its half")


def _random_commands(plant: Plant, dt_s: float, n: int = 3, duration_s: float = 60.0,
                     hold_s: float = 5.0) -> np.ndarray:
    """Commands (n, K, m) changing every ``hold_s`` within the middle of each band."""
    info = plant.info()
    k_steps = int(round(duration_s / dt_s))
    every = max(1, int(round(hold_s / dt_s)))
    rng = np.random.default_rng(20)
    out = _held(plant, duration_s, dt_s, n)
    for i, inp in enumerate(info.inputs):
        lo, hi = inp.design_band
        mid_lo = inp.operating + 0.25 * (lo - inp.operating)
        mid_hi = inp.operating + 0.25 * (hi - inp.operating)
        levels = rng.uniform(mid_lo, mid_hi, size=(n, -(-k_steps // every)))
        out[:, :, i] = np.repeat(levels, every, axis=1)[:, :k_steps]
    return out


def _check_determinism(plant: Plant, drift_s: float) -> CheckResult:
    dt = float(plant.info().dt_s)
    cmd = _random_commands(plant, dt)
    first, second = simulate_rk4(plant, cmd, dt), simulate_rk4(plant, cmd, dt)
    if not np.array_equal(first, second, equal_nan=True):
        return CheckResult("determinism", False,
                           "the same commands twice give different states",
                           "draw any randomness from a seeded numpy Generator held by the "
                           "plant's parameters, and keep no state between calls")
    return CheckResult("determinism", True, "bit for bit")


def _check_vectorised(plant: Plant, drift_s: float) -> CheckResult:
    dt = float(plant.info().dt_s)
    cmd = _random_commands(plant, dt)
    batch = simulate_rk4(plant, cmd, dt)
    alone = np.concatenate([simulate_rk4(plant, cmd[i:i + 1], dt) for i in range(len(cmd))])
    scale = np.maximum(np.abs(alone).max(axis=(0, 1)), 1.0)
    error = float(np.max(np.abs(batch - alone) / scale))
    if not error <= 1e-9:
        return CheckResult("vectorised", False,
                           f"a batch of {len(cmd)} trials differs from each trial alone by "
                           f"{error:.3g} (relative)",
                           "let derivatives() treat each row of its batch on its own "
                           "(elementwise over the leading axis)")
    return CheckResult("vectorised", True, f"batch and single trials agree to {error:.1g}")


_CHECKS = (("steady", _check_steady), ("drift", _check_drift), ("stable", _check_stable),
           ("heading_unit", _check_heading_unit),
           ("heading_continuity", _check_heading_continuity), ("bands", _check_bands),
           ("step", _check_step), ("determinism", _check_determinism),
           ("vectorised", _check_vectorised))
