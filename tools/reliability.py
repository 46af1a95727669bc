"""Reliability campaigns: the figures of the fault-injection harness, each re-runnable.

    python -m tools.reliability bus [--transactions 100000] [--rate 0.05] [--seed 1]
    python -m tools.reliability checksum [--errors 1000000]
    python -m tools.reliability reset [--events 40]
    python -m tools.reliability sensors
    python -m tools.reliability blacklisted [--seed 0]
    python -m tools.reliability fuzz [--inputs 1000000]
    python -m tools.reliability soak [--days 7]

(SIGKILLs of ``adcs run``: ``python -m tools.power_cut``.) Every campaign runs the real
flight software (``AdcsThread`` through the flight scheduler) against the emulated board in
the truth world, with the faults of :mod:`fakes.faults` between them, and prints JSON.
"""

from __future__ import annotations

import argparse
import math
import random
import sys
import time

import numpy as np

from hal.icd import protocol as p
from tools.cli import emit_json

TRANSACTIONS_PER_TICK = 4.0  # two agreeing housekeeping reads, two reference copies, retries


def _closed_loop():
    from tools.sim import closed_loop

    return closed_loop


# --- bus faults --------------------------------------------------------------------------------


def bus_campaign(transactions: int = 100_000, rate: float = 0.05, seed: int = 1) -> dict:
    """Sun pointing with a fraction ``rate`` of bus transactions faulted."""
    duration = math.ceil(transactions / TRANSACTIONS_PER_TICK)
    spec = f"bus={rate},seed={seed}"
    # A crash would end the run: the report's crash count is its completing.
    result = _closed_loop().run("sun-pointing", seed=seed, duration=duration, faults=spec)
    inj = result["injected"]
    counted = inj["obc_counted"]
    master_counted = sum(
        counted[k] for k in ("checksum_errors", "frame_errors", "bus_errors", "disagreements")
    )
    # A frame that passed the checksum but found no partner before the read gave up is
    # counted "unconfirmed": corrupted or not, the OBC cannot tell, so it bounds the count.
    unconfirmed = counted["unconfirmed"]
    return {
        "spec": spec,
        "ticks": result["scheduler"]["ticks"],
        "missed_ticks": result["scheduler"]["missed"],
        "transactions": inj["transactions"],
        "faults_injected": inj["effective_faults"],
        "fault_fraction": inj["effective_faults"] / inj["transactions"],
        "by_kind": inj["by_kind"],
        "faults_the_master_can_see": inj["master_can_see"],
        "counted_by_the_obc": master_counted,
        "unconfirmed_frames": unconfirmed,
        "every_fault_the_master_can_see_counted": master_counted
        <= inj["master_can_see"]
        <= master_counted + unconfirmed,
        "silent_write_faults": {
            "rejected_by_pic_reported_by_bit_13": inj["silent_writes"]["rejected"],
            "taken_by_pic": inj["silent_writes"]["taken"],
            # a mode frame landing as an algONOFF write: found by the read-back after it
            "taken_then_undone_by_the_obc": counted["alg_onoff_restored"],
        },
        "pic_rejections_reaching_the_obc": inj["bit_13_reports"]["reported"],
        "pic_rejections_lost_on_the_bus": inj["bit_13_reports"]["lost"],
        "pic_rejections_counted": counted["pic_rejections"],
        "operations_failed": counted["failures"],
        "wrong_frames_accepted_into_ad": inj["wrong_frames_accepted"],
        "crashes": 0,
        "ads_failures": result["faults"]["ads_failures"],
        "pic_watchdog_resets": result["faults"]["pic_watchdog_resets"],
        "housekeeping_rows": result["housekeeping"]["stored"],
        "housekeeping_integrity": result["housekeeping"]["integrity"],
        "wall_s": result["wall_s"],
    }


# --- the checksum's blind spot --------------------------------------------------------------


def checksum_campaign(errors: int = 1_000_000, seed: int = 2) -> dict:
    """Random 2-bit errors in housekeeping frames as the PIC sends them (30 data bytes and
    the checksum): the fraction the Appendix G checksum misses. Then a closed-loop run in
    which every faulted answer carries a 2-bit error: what reached the ADS."""
    rng = np.random.default_rng(seed)
    frames = _sample_frames(64, seed)
    bits = len(frames[0]) * 8
    missed = 0
    done = 0
    batch = 50_000
    while done < errors:
        n = min(batch, errors - done)
        which = rng.integers(0, len(frames), n)
        i = rng.integers(0, bits, n)
        j = (i + rng.integers(1, bits, n)) % bits  # a second, different bit
        for f, a, b in zip(which.tolist(), i.tolist(), j.tolist(), strict=True):
            frame = bytearray(frames[f])
            frame[a >> 3] ^= 1 << (a & 7)
            frame[b >> 3] ^= 1 << (b & 7)
            try:
                p.decode_housekeeping(bytes(frame))
                missed += 1
            except p.ProtocolError:
                pass
        done += n
    # Flip2 only, on a third of all transactions: the repeated read must stop every one.
    run = _closed_loop().run(
        "sun-pointing", seed=seed, duration=3000, faults=f"flip2=0.3,seed={seed}"
    )
    return {
        "two_bit_errors": errors,
        "undetected_by_checksum": missed,
        "undetected_rate": missed / errors,
        "closed_loop_run": {
            "transactions": run["injected"]["transactions"],
            "two_bit_errors_injected": run["injected"]["by_kind"].get("flip2", 0),
            "disagreements_caught": run["injected"]["obc_counted"]["disagreements"],
            "wrong_frames_accepted_into_ad": run["injected"]["wrong_frames_accepted"],
        },
    }


def _sample_frames(count: int, seed: int) -> list[bytes]:
    """Housekeeping frames of a sun-pointing run (real samples, not random bytes)."""
    frames: list[bytes] = []

    def keep(thread, record, truth) -> None:
        if record.raw is not None and len(frames) < count and record.tick % 40 == 0:
            frames.append(bytes(record.raw))

    _closed_loop().run("sun-pointing", seed=seed, duration=40 * count + 60, observer=keep)
    return frames


# --- PIC reset and single-event upsets ---------------------------------------------------------


def reset_campaign(events: int = 40, seed: int = 3) -> dict:
    """PIC resets in mid-transaction and SEUs of its state bytes at random moments of
    sun pointing (after PS is entered); per event: ticks until the OBC sees it, ticks
    until the PIC is back in PS, and whether a reference was sent to a PIC not in PS."""
    rng = random.Random(seed)
    first, spacing = 200.0, 60.0
    times = [first + k * spacing + rng.uniform(0, 30) for k in range(events)]
    kinds = [rng.choice(("pic-reset", "seu=mode", "seu=alg")) for _ in times]
    spec = ",".join(f"{k}@{t:.1f}" for k, t in zip(kinds, times, strict=True))
    ticks: list[dict] = []

    def watch(thread, record, truth) -> None:
        hk = record.housekeeping
        est = record.ads.estimate if record.ads else None
        error = None
        if est is not None and est.q is not None:
            from flightsw.ads.quaternion import angle_between

            error = math.degrees(angle_between(est.q, truth.q))
        ticks.append(
            {
                "t": truth.elapsed_s,
                "pic": hk.mode.name if hk else None,
                "writes": thread.reference_writes,
                "knowledge_deg": error,
            }
        )

    result = _closed_loop().run(
        "sun-pointing", seed=seed, duration=times[-1] + 60, faults=spec, observer=watch
    )
    per_event = []
    for applied in result["injected"]["board_faults_applied"]:
        when, fault = applied["t"], applied["fault"]
        k0 = next(i for i, s in enumerate(ticks) if s["t"] >= when)
        seen = next((i - k0 for i in range(k0, len(ticks)) if ticks[i]["pic"] != "PS"), None)
        back = None
        if seen is not None:
            back = next(
                (i - k0 for i in range(k0 + seen, len(ticks)) if ticks[i]["pic"] == "PS"), None
            )
        sent_to_wrong_mode = 0
        if seen is not None and back is not None:
            for i in range(k0 + seen, k0 + back):
                before = ticks[i - 1]["writes"] if i else 0
                sent_to_wrong_mode += ticks[i]["writes"] > before
        window = [ticks[i]["knowledge_deg"] for i in range(k0, min(len(ticks), k0 + 10))]
        per_event.append(
            {
                "t": when,
                "fault": fault.rstrip("="),
                "ticks_to_detect": seen,
                "ticks_back_in_ps": back,
                "references_sent_to_a_pic_not_in_ps": sent_to_wrong_mode,
                "knowledge_error_max_deg_next_10_ticks": max(
                    (w for w in window if w is not None), default=None
                ),
            }
        )
    detect = [e["ticks_to_detect"] for e in per_event]
    back = [e["ticks_back_in_ps"] for e in per_event]
    return {
        "events": len(per_event),
        "detected": sum(d is not None for d in detect),
        "ticks_to_detect_max": max((d for d in detect if d is not None), default=None),
        "ticks_back_in_ps_max": max((b for b in back if b is not None), default=None),
        "references_sent_to_a_pic_not_in_ps": sum(
            e["references_sent_to_a_pic_not_in_ps"] for e in per_event
        ),
        "pic_watchdog_resets": result["faults"]["pic_watchdog_resets"],
        "per_event": per_event,
    }


# --- sensor faults ---------------------------------------------------------------------------


SENSOR_FAULTS = (
    "sun-dead={n}",
    "sun-drift={n}:-2",
    "mag-stuck={a}",
    "mag-drift={a}:2",
    # and the board's own faults, which its error vector must show
    "adc-stuck=2048",
    "mux-dead=1",
    "mux-dead=2",
    "ref-failed=1v22",
    "ref-failed=2v5",
    "coil-open=x",  # seen only while driven (≥ 5 % duty): early in detumbling, from B-dot
)


def sensor_campaign(seed: int = 4, at_s: float = 600.0, watch_s: float = 3600.0) -> dict:
    """Each sensor and board fault of :mod:`fakes.faults` during sun pointing: ticks from
    the fault until housekeeping shows it (the PIC's error vector or the OBC's plausibility
    flags), and for a drift the calibration error it had reached by then."""
    out = {}
    lit = _lit_sensor(seed, at_s)  # the sun sensor facing the Sun at ``at_s``
    for pattern in SENSOR_FAULTS:
        # The sun sensor facing the Sun when the fault strikes, so there is light to lose.
        scenario, when = (
            ("detumble", 60.0) if pattern.startswith("coil") else ("sun-pointing", at_s)
        )
        spec = pattern.format(n=lit, a="a") + f"@{when}"
        rows: list[tuple[float, int, tuple]] = []

        def watch(thread, record, truth, rows=rows) -> None:
            hk = record.housekeeping
            flags = record.ads.implausible if record.ads else ()
            rows.append((truth.elapsed_s, int(hk.error) if hk else 0, flags))

        _closed_loop().run(
            scenario, seed=seed, duration=when + watch_s, faults=spec, observer=watch
        )
        shown = next(
            (
                (t, flags, err)
                for t, err, flags in rows
                if t >= when and (flags or err & ~int(p.ErrorFlags.I2C))
            ),
            None,
        )
        figures: dict = {"visible_after_ticks": None}
        if shown is not None:
            t, flags, err = shown
            figures = {
                "visible_after_ticks": round(t - when),
                "shown_as": list(flags) or [_error_names(err)],
            }
            if "drift" in spec:  # the calibration error it took
                rate = float(spec.split(":")[1].split("@")[0])
                figures["gain_when_visible"] = round(1 + rate * (t - when) / 3600, 3)
        out[spec] = {"scenario": scenario, **figures}
    return out


def blacklisted_accuracy(
    seed: int = 0, duration: float | None = None, after_s: float = 1000.0
) -> dict:
    """TS5.3c with one sensor failed from the start and black-listed by ground, against
    TS5.3c healthy: each sun sensor dead in turn, and the magnetometer lost (all three
    axes stuck and black-listed), where the selector must turn to tertiary operation.
    Errors are compared over the same ticks, from ``after_s`` on (the healthy run has
    converged by then), rather than each run's own "after convergence"."""
    from flightsw.ads.config import Blacklist
    from tools.sim import ts5

    def figures(run: dict) -> dict:
        s = run.pop("series")
        t, e, lit = (np.asarray(s[k]) for k in ("t", "attitude_error_deg", "sunlit"))
        window = t >= after_s
        return {
            "sunlit_rms_deg": _rms(e[window & lit]),
            "eclipse_rms_deg": _rms(e[window & ~lit]),
            "max_deg": float(e[window].max()) if window.any() else None,
            "switches": [sw[1] for sw in run["operation_switches"]],
        }

    def ts5_3c(**kw) -> dict:
        return ts5.ts5_3c(seed=seed, duration=duration, keep_series=True, **kw)

    healthy = figures(ts5_3c())
    out = {"from_s": after_s, "healthy": healthy, "sun_sensor_dead_and_blacklisted": {}}
    for n in range(1, 7):
        f = figures(ts5_3c(faults=f"sun-dead={n}@0", blacklist=Blacklist(sun=frozenset({n - 1}))))
        f["sunlit_rms_increase_deg"] = f["sunlit_rms_deg"] - healthy["sunlit_rms_deg"]
        out["sun_sensor_dead_and_blacklisted"][str(n)] = f
    lost = ts5_3c(
        faults="mag-stuck=a@0,mag-stuck=b@0,mag-stuck=c@0",
        blacklist=Blacklist(mag=frozenset({0, 1, 2})),
    )
    out["magnetometer_lost_and_blacklisted"] = figures(lost)
    out["worst_sunlit_rms_increase_deg"] = max(
        v["sunlit_rms_increase_deg"] for v in out["sun_sensor_dead_and_blacklisted"].values()
    )
    return out


def _rms(values: np.ndarray) -> float | None:
    return float(np.sqrt(np.mean(values**2))) if values.size else None


def _error_names(error: int) -> str:
    from flightsw.telemetry import error_names

    return "PIC error vector: " + error_names(p.ErrorFlags(error))


def _lit_sensor(seed: int, at_s: float) -> int:
    seen: dict[int, np.ndarray] = {}

    def watch(thread, record, truth) -> None:
        if record.housekeeping is not None and abs(truth.elapsed_s - at_s) < 0.5:
            seen[0] = np.array(record.housekeeping.sun)

    _closed_loop().run("sun-pointing", seed=seed, duration=at_s + 2, observer=watch)
    return int(np.argmax(seen[0])) + 1


# --- soak ------------------------------------------------------------------------------------


def soak(days: float = 7.0, seed: int = 5) -> dict:
    """The mission scenario for ``days`` simulated days through the flight scheduler."""
    result = _closed_loop().run("mission", seed=seed, duration=days * 86400.0, soak=True)
    return {
        "simulated_days": days,
        "ticks": result["scheduler"]["ticks"],
        "missed_ticks": result["scheduler"]["missed"],
        "housekeeping_rows": result["housekeeping"]["stored"],
        "housekeeping_integrity": result["housekeeping"]["integrity"],
        "memory": result["memory"],
        "faults": result["faults"],
        "wall_s": result["wall_s"],
        "speed_x": result["speed_x"],
    }


# --- command line ------------------------------------------------------------------------------


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("--json", metavar="PATH", help="also write the result to PATH")
    sub = parser.add_subparsers(dest="campaign", required=True)
    b = sub.add_parser("bus", parents=[common])
    b.add_argument("--transactions", type=int, default=100_000)
    b.add_argument("--rate", type=float, default=0.05)
    b.add_argument("--seed", type=int, default=1)
    c = sub.add_parser("checksum", parents=[common])
    c.add_argument("--errors", type=int, default=1_000_000)
    r = sub.add_parser("reset", parents=[common])
    r.add_argument("--events", type=int, default=40)
    sub.add_parser("sensors", parents=[common])
    bl = sub.add_parser("blacklisted", parents=[common])
    bl.add_argument("--seed", type=int, default=0)
    f = sub.add_parser("fuzz", parents=[common])
    f.add_argument("--inputs", type=int, default=1_000_000)
    f.add_argument("--seed", type=int, default=6)
    s = sub.add_parser("soak", parents=[common])
    s.add_argument("--days", type=float, default=7.0)
    args = parser.parse_args(argv)
    started = time.perf_counter()
    if args.campaign == "bus":
        out = bus_campaign(args.transactions, args.rate, args.seed)
    elif args.campaign == "checksum":
        out = checksum_campaign(args.errors)
    elif args.campaign == "reset":
        out = reset_campaign(args.events)
    elif args.campaign == "sensors":
        out = sensor_campaign()
    elif args.campaign == "blacklisted":
        out = blacklisted_accuracy(args.seed)
    elif args.campaign == "fuzz":
        from tools.fuzz import fuzz_all

        out = fuzz_all(args.inputs, args.seed)
    else:
        out = soak(args.days)
    out["campaign_wall_s"] = time.perf_counter() - started
    return emit_json(out, args.json)


if __name__ == "__main__":
    sys.exit(main())
