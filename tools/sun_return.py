"""What the Sun's return finds in PS: one closed-loop run, a line per eclipse exit.

    python -m tools.sun_return SCENARIO --seed N [--truth dispersed]
        [--ground-inertia-error F] [--ads NAME=VALUE ...] [--control NAME=VALUE ...]
        [--above DEG] [--json PATH]

For each PS tick at which the satellite comes out of the Earth's shadow into full sunlight
(the truth's lit fraction reaching 1), and at fixed offsets after it: the true pointing
error of the Sun corner, the error the estimate believes, the angle between the measured
field and the Sun line, and how much of the error is a rotation about the field line —
``|ê·b̂|``, ``ê`` the unit axis of the smallest rotation that takes the Sun corner onto the
Sun. That rotation is the one no magnetorquer can make (its torque is always across the
field) and the one the magnetometer cannot see in eclipse. Per sunlit arc: the samples above
``--above`` degrees and when the last of them was.

Then what the judged sunlit samples above ``--above`` are made of (docs/honest_truth.md,
"A roll the priority pumps"): how many of them slewed, how many had the body turning faster
than ``--fast-roll`` about the Sun corner (the roll PS's priority pumps), and how many had
the estimate agreeing with the truth (believed and true error within 1.5°: the loop's
error, not the knowledge's). ``--trace PATH.csv`` writes every tick.

A measuring instrument for docs/honest_truth.md ("What the Sun's return finds"); the run is
the same as ``adcs sim SCENARIO`` with the same options, and the report's sunlit p95 is
printed beside it.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
from dataclasses import dataclass

import numpy as np

from flightsw.ads.quaternion import attitude_matrix, vector_angle
from hal.icd import protocol as p
from hal.icd.pointing import SUN_CORNER_BODY
from hal.pic.control import CrossProductPD
from tools.cli import _ads_setting, _control_setting

OFFSETS_S = (0, 60, 120, 200, 300, 450, 600, 900)
# the judged part of an arc after the exit, in ticks of 1 s (an orbit's sunlit part is ~3,900 s)
ARC_S = 3600
AGREES_DEG = 1.5  # believed and true error this close: the estimate agrees with the truth


@dataclass
class Sample:
    """One tick: what the report judges, and the geometry of the error."""

    t_s: float
    sunlit: bool
    ps: bool
    slewing: bool
    true_error_deg: float
    believed_error_deg: float  # NaN without an estimate
    field_sun_deg: float  # the measured field against the true Sun line (NaN: no field)
    about_field: float  # |ê·b̂| (NaN: no field, or no error)
    roll_deg_s: float  # the true body rate about the Sun corner
    field_corner: float  # b̂·â, â the Sun corner (NaN: no field): the priority's geometry
    # PS's law about the Sun corner, N·m, rebuilt from the reference the PIC decoded and the
    # field the OBC measured: the torque it asks for, and the one it makes across the field
    # (NaN: not PS with magnetorquers, no reference or no field)
    roll_torque_asked_nm: float = math.nan
    roll_torque_made_nm: float = math.nan
    judged: bool = False  # the report judges it (PS, settled): set after the run


def _angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    """The slew's own measure (:func:`flightsw.ads.quaternion.vector_angle`), in degrees."""
    return math.degrees(vector_angle(a, b))


class SunReturnObserver:
    """The closed loop's ``observer``: a :class:`Sample` per tick."""

    def __init__(self) -> None:
        self.samples: list[Sample] = []
        self._law: CrossProductPD | None = None  # PS's law with the run's tuning (one run)

    def __call__(self, thread, record, truth) -> None:
        sun_eci = truth.sun_eci / np.linalg.norm(truth.sun_eci)
        sun_body = attitude_matrix(truth.q) @ sun_eci
        believed = math.nan
        about_field = field_sun = math.nan
        ads = record.ads
        if ads is not None and ads.estimate.q is not None:
            believed = _angle_deg(attitude_matrix(ads.estimate.q) @ sun_eci, SUN_CORNER_BODY)
        field = None if ads is None else ads.measurements.field_body_t
        corner = math.nan
        if field is not None:
            b_hat = np.asarray(field) / np.linalg.norm(field)
            corner = float(b_hat @ SUN_CORNER_BODY)
            field_sun = _angle_deg(b_hat, sun_body)
            axis = np.cross(SUN_CORNER_BODY, sun_body)
            size = float(np.linalg.norm(axis))
            if size > 0:
                about_field = abs(float(axis @ b_hat)) / size
        self.samples.append(
            Sample(
                truth.elapsed_s,
                truth.eclipse_fraction >= 1.0,  # the lit fraction: 1 in full sunlight
                thread.modes.mode.value == "PS",
                bool(thread.guidance.slewing),
                _angle_deg(sun_body, SUN_CORNER_BODY),
                believed,
                field_sun,
                about_field,
                math.degrees(float(np.asarray(truth.w_body) @ SUN_CORNER_BODY)),
                corner,
                *self._roll_torques(thread, record, field),
            )
        )

    def _roll_torques(self, thread, record, field) -> tuple[float, float]:
        """PS's law about the Sun corner this tick, ``(asked, made)`` in N·m
        (:class:`hal.pic.control.CrossProductPD`: its PD on the decoded reference, then the
        priority across ``field``); NaN outside PS with magnetorquers or without either."""
        control = thread.guidance.control
        reference = getattr(record, "reference", None)
        if (
            thread.modes.mode.value != "PS"
            or control.actuator != "magnetorquers"
            or reference is None
            or field is None
        ):
            return math.nan, math.nan
        if self._law is None:
            self._law = CrossProductPD(tuning=control.gains())
        asked, made = self._law.across_field(
            np.asarray(reference.q[:3]), np.asarray(reference.w), np.asarray(field), p.Mode.PS
        )
        return float(asked @ SUN_CORNER_BODY), float(made @ SUN_CORNER_BODY)


def mark_judged(samples: list[Sample], ps_entries: list[float], settle_s: float) -> None:
    """Mark the samples the report judges (:func:`tools.sim.closed_loop.settled_in_ps`),
    ``ps_entries`` the times PS was entered (the report's ``transitions``)."""
    from tools.sim.closed_loop import settled_in_ps

    if not ps_entries:
        return
    t = np.array([x.t_s for x in samples])
    mode = np.array(["PS" if x.ps else "" for x in samples])
    judged = settled_in_ps(t, mode, np.array(ps_entries), settle_s)
    for x, flag in zip(samples, judged, strict=True):
        x.judged = bool(flag)


def above_made_of(samples: list[Sample], above_deg: float, fast_roll_deg_s: float) -> dict:
    """The judged sunlit samples above ``above_deg``: how many, and the shares of them that
    slewed, turned faster than ``fast_roll_deg_s`` about the Sun corner, and had the
    estimate agreeing (within :data:`AGREES_DEG`); the median roll among them and over
    every judged sunlit sample."""
    judged = [x for x in samples if x.judged and x.sunlit]
    high = [x for x in judged if x.true_error_deg > above_deg]

    def share(test) -> float | None:
        return sum(1 for x in high if test(x)) / len(high) if high else None

    def median_roll(xs: list[Sample]) -> float | None:
        return float(np.median([abs(x.roll_deg_s) for x in xs])) if xs else None

    return {
        "judged_sunlit": len(judged),
        "above": len(high),
        "slewing": share(lambda x: x.slewing),
        "fast_roll": share(lambda x: abs(x.roll_deg_s) > fast_roll_deg_s),
        "estimate_agrees": share(
            lambda x: abs(x.true_error_deg - x.believed_error_deg) < AGREES_DEG
        ),
        "median_roll_deg_s": median_roll(high),
        "median_roll_all_deg_s": median_roll(judged),
    }


def write_trace(samples: list[Sample], path: str) -> None:
    """Every tick's :class:`Sample` as CSV."""
    names = list(Sample.__dataclass_fields__)
    with open(path, "w", newline="") as f:
        out = csv.writer(f)
        out.writerow(names)
        for x in samples:
            out.writerow([getattr(x, n) for n in names])


def exits(samples: list[Sample], above_deg: float) -> list[dict]:
    """A record per PS eclipse exit: the samples at :data:`OFFSETS_S` after it, and the
    arc's samples above ``above_deg`` over the next :data:`ARC_S` seconds."""
    found = []
    for i in range(1, len(samples)):
        s = samples[i]
        if not (s.sunlit and s.ps and not samples[i - 1].sunlit):
            continue
        arc = [x for x in samples[i : i + ARC_S] if x.sunlit and x.ps]
        high = [x.t_s - s.t_s for x in arc if x.true_error_deg > above_deg]
        found.append(
            {
                "t_s": s.t_s,
                "after": {
                    dt: {
                        "true_deg": x.true_error_deg,
                        "believed_deg": x.believed_error_deg,
                        "field_sun_deg": x.field_sun_deg,
                        "about_field": x.about_field,
                        "slewing": x.slewing,
                    }
                    for dt in OFFSETS_S
                    if i + dt < len(samples)
                    for x in (samples[i + dt],)
                },
                "arc_samples": len(arc),
                "above": len(high),
                "last_above_s": max(high) if high else None,
            }
        )
    return found


def _print(found: list[dict], above_deg: float) -> None:
    for e in found:
        last = e["last_above_s"]
        print(
            f"exit at {e['t_s']:.0f} s: {e['above']} of {e['arc_samples']} sunlit samples "
            f"above {above_deg:g} deg" + ("" if last is None else f", the last at +{last:.0f} s")
        )
        print("   +s   true  believed  field-Sun  about field  slewing")
        for dt, x in e["after"].items():
            slewing = "yes" if x["slewing"] else "no"
            print(
                f"  {dt:4d}  {x['true_deg']:5.1f}  {x['believed_deg']:8.1f}  "
                f"{x['field_sun_deg']:9.0f}  {x['about_field']:11.2f}  {slewing}"
            )


def main(argv: list[str] | None = None) -> int:
    from tools.sim import closed_loop

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenario", choices=sorted(closed_loop.SCENARIOS))
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--duration", type=float)
    ap.add_argument("--truth", choices=("nominal", "dispersed"), default="nominal")
    ap.add_argument(
        "--truth-dispersions",
        metavar="FILE.toml",
        help="what --truth dispersed draws from (default: fakes/world/dispersions.toml); a "
        "parameter left out of it is nominal, the others drawn as with the whole file",
    )
    ap.add_argument("--ground-inertia-error", type=float, dest="inertia_error")
    ap.add_argument("--ads", action="append", type=_ads_setting, default=[])
    ap.add_argument("--control", action="append", type=_control_setting, default=[])
    ap.add_argument("--guidance", choices=("estimate", "truth"), default="estimate")
    ap.add_argument("--above", type=float, default=5.0, help="threshold, degrees (5)")
    ap.add_argument(
        "--fast-roll",
        type=float,
        default=0.2,
        help="a rate about the Sun corner counted as a spun-up roll, deg/s (0.2)",
    )
    ap.add_argument("--json", help="also write the exits and the run's report here")
    ap.add_argument("--trace", metavar="PATH.csv", help="also write every tick here")
    args = ap.parse_args(argv)
    observer = SunReturnObserver()
    report = closed_loop.run(
        args.scenario,
        seed=args.seed,
        duration=args.duration,
        truth=args.truth,
        dispersions=args.truth_dispersions,
        inertia_error=args.inertia_error,
        ads_options=dict(args.ads),
        control_options=dict(args.control),
        guidance=args.guidance,
        observer=observer,
    )
    found = exits(observer.samples, args.above)
    entries = [tr[0] for tr in report["transitions"] if tr[1] == "PS"]
    mark_judged(observer.samples, entries, closed_loop.SCENARIOS[args.scenario].settle_s)
    made_of = above_made_of(observer.samples, args.above, args.fast_roll)
    sunlit = report["pointing_error_deg"]["sunlit"]  # None: no sunlit PS sample judged
    p95 = "none judged" if sunlit is None else f"{sunlit['p95']:.2f} deg"
    print(f"{args.scenario} seed {args.seed}: sunlit pointing p95 {p95}")
    _print(found, args.above)
    _print_made_of(made_of, args.above, args.fast_roll)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(
                {"exits": found, "above": made_of, "report": report}, f, indent=1, default=str
            )
    if args.trace:
        write_trace(observer.samples, args.trace)
    return 0


def _print_made_of(m: dict, above_deg: float, fast_roll_deg_s: float) -> None:
    print(f"judged sunlit samples above {above_deg:g} deg: {m['above']} of {m['judged_sunlit']}")
    if m["above"]:
        print(
            f"  slewing {m['slewing']:.2f}, roll faster than {fast_roll_deg_s:g} deg/s "
            f"{m['fast_roll']:.2f}, estimate agrees {m['estimate_agrees']:.2f}; median roll "
            f"{m['median_roll_deg_s']:.2f} deg/s ({m['median_roll_all_deg_s']:.2f} over all "
            "judged sunlit samples)"
        )


if __name__ == "__main__":
    raise SystemExit(main())
