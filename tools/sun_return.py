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

A measuring instrument for docs/honest_truth.md ("What the Sun's return finds"); the run is
the same as ``adcs sim SCENARIO`` with the same options, and the report's sunlit p95 is
printed beside it.
"""

from __future__ import annotations

import argparse
import json
import math
from dataclasses import dataclass

import numpy as np

from flightsw.ads.quaternion import attitude_matrix, vector_angle
from hal.icd.pointing import SUN_CORNER_BODY
from tools.cli import _ads_setting, _control_setting

OFFSETS_S = (0, 60, 120, 200, 300, 450, 600, 900)
# the judged part of an arc after the exit, in ticks of 1 s (an orbit's sunlit part is ~3,900 s)
ARC_S = 3600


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


def _angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    """The slew's own measure (:func:`flightsw.ads.quaternion.vector_angle`), in degrees."""
    return math.degrees(vector_angle(a, b))


class SunReturnObserver:
    """The closed loop's ``observer``: a :class:`Sample` per tick."""

    def __init__(self) -> None:
        self.samples: list[Sample] = []

    def __call__(self, thread, record, truth) -> None:
        sun_eci = truth.sun_eci / np.linalg.norm(truth.sun_eci)
        sun_body = attitude_matrix(truth.q) @ sun_eci
        believed = math.nan
        about_field = field_sun = math.nan
        ads = record.ads
        if ads is not None and ads.estimate.q is not None:
            believed = _angle_deg(attitude_matrix(ads.estimate.q) @ sun_eci, SUN_CORNER_BODY)
        field = None if ads is None else ads.measurements.field_body_t
        if field is not None:
            b_hat = np.asarray(field) / np.linalg.norm(field)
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
            )
        )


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
    ap.add_argument("--json", help="also write the exits and the run's report here")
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
    sunlit = report["pointing_error_deg"]["sunlit"]  # None: no sunlit PS sample judged
    p95 = "none judged" if sunlit is None else f"{sunlit['p95']:.2f} deg"
    print(f"{args.scenario} seed {args.seed}: sunlit pointing p95 {p95}")
    _print(found, args.above)
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"exits": found, "report": report}, f, indent=1, default=str)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
