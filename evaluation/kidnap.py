"""Judged from the truth: how the belief took teleports (kidnappings), and where the map's places are.

Pure functions of a ``RunRecord`` (the only file read is the scenario, for its ``[expect]``). A
teleport is a jump of the true pose without distance driven (``teleport_times``); after each, the
belief must stop claiming to be localised and be localised again near the truth
(``kidnap_metrics``); a kidnapped scenario's ``[expect.kidnap]`` turns that into pass or fail
(``expectations``), written to ``metrics.json`` with the believed-pose error over the steps after
each teleport (``trajectory.csv`` has it at every step, ``error_m``).
"""

from __future__ import annotations

import math
from typing import Any

from evaluation.report import RunRecord, believed_to_world, percentile
from worlds.scenario import load_scenario

TELEPORT_JUMP_M = 0.3
"""Two consecutive truth samples this far apart, with less than a third of it driven: the robot was carried."""


def belief_errors(record: RunRecord) -> list[float]:
    """Distance between the believed pose (in the world frame) and the truth at every belief sample, metres."""
    out = []
    for b in record.beliefs:
        wx, wy = believed_to_world(record.start_pose, b.believed_x_m, b.believed_y_m)
        out.append(math.hypot(wx - b.true_x_m, wy - b.true_y_m))
    return out


def teleport_times(record: RunRecord) -> list[float]:
    """Simulated times at which the truth jumped (scenario teleports and interventions), seconds."""
    times = []
    for a, b in zip(record.truth, record.truth[1:], strict=False):
        jump = math.hypot(b.x_m - a.x_m, b.y_m - a.y_m)
        if jump > TELEPORT_JUMP_M and b.distance_m - a.distance_m < jump / 3:
            times.append(b.sim_time_s)
    return times


def kidnap_metrics(record: RunRecord, *, relocalised_error_m: float = 0.5,
                   error_bound_m: float = 1.0) -> dict[str, Any]:
    """How the belief took each teleport, judged from the truth (the kidnapped scenarios' ``[expect.kidnap]``).

    For each teleport: at which observation after it the belief stopped claiming to be localised
    (``detected_after_steps``, 1 = the first one), at which it was localised again within
    ``relocalised_error_m`` of the truth (``relocalised_after_steps``) and the believed-pose error at
    each of the first 15 observations. Over the run: the belief samples that claimed to be localised
    while more than ``error_bound_m`` from the truth (the first sample excluded: nothing is known yet).
    """
    errors = belief_errors(record)
    events = []
    for t in teleport_times(record):
        after = [(b, e) for b, e in zip(record.beliefs, errors, strict=True) if b.sim_time_s >= t]
        detected = next((k + 1 for k, (b, _) in enumerate(after) if not b.localised), None)
        relocalised = next((k + 1 for k, (b, e) in enumerate(after) if detected is not None and k + 1 > detected
                            and b.localised and e <= relocalised_error_m), None)
        events.append({"at_s": round(t, 2), "at_step": after[0][0].step if after else None,
                       "coverage": next((round(x.coverage_fraction, 3) for x in record.truth if x.sim_time_s >= t),
                                        None),
                       "detected_after_steps": detected, "relocalised_after_steps": relocalised,
                       "errors_m": [round(e, 2) for _, e in after[:15]],
                       "localised": [bool(b.localised) for b, _ in after[:15]]})
    wrong = [(b.step, round(e, 2)) for b, e in list(zip(record.beliefs, errors, strict=True))[1:]
             if b.localised and e > error_bound_m]
    return {"teleports": events, "localised_while_wrong": len(wrong), "localised_while_wrong_steps": wrong[:20],
            "error_m_max": round(max(errors), 3) if errors else None,
            "error_m_final": round(errors[-1], 3) if errors else None}


def place_errors(record: RunRecord) -> dict[str, float | None]:
    """Where the map's places are against the truth, median and p90 metres.

    At every localised belief sample: the distance from the true position to the final pose of the
    belief's place (world frame). A map whose places are where the true trajectory put them keeps it
    small, kidnappings included.
    """
    snap = record.snapshot
    if snap is None:
        return {"place_error_m_p50": None, "place_error_m_p90": None}
    where = {p.place_id: believed_to_world(record.start_pose, p.x_m, p.y_m) for p in snap.places}
    d = [math.hypot(where[b.place_id][0] - b.true_x_m, where[b.place_id][1] - b.true_y_m)
         for b in record.beliefs if b.localised and b.place_id in where]
    return {"place_error_m_p50": percentile(d, 0.5), "place_error_m_p90": percentile(d, 0.9)}


def expectations(record: RunRecord, kidnap: dict[str, Any]) -> dict[str, Any] | None:
    """The scenario's ``[expect]`` checked against the run (None when the scenario asserts nothing)."""
    path = record.parameters.get("scenario")
    if not path:
        return None
    expect = load_scenario(path).expect
    if expect.kidnap is None:
        return None
    k = expect.kidnap
    failures = []
    if not kidnap["teleports"]:
        failures.append("no teleport happened")
    for event in kidnap["teleports"]:
        if event["detected_after_steps"] is None or event["detected_after_steps"] > k.detected_within_steps:
            failures.append(f"teleport at {event['at_s']} s: detected after {event['detected_after_steps']} steps "
                            f"(at most {k.detected_within_steps})")
        if event["relocalised_after_steps"] is None or event["relocalised_after_steps"] > k.relocalised_within_steps:
            failures.append(f"teleport at {event['at_s']} s: re-localised within {k.relocalised_error_m} m after "
                            f"{event['relocalised_after_steps']} steps (at most {k.relocalised_within_steps})")
    if kidnap["localised_while_wrong"]:
        failures.append(f"{kidnap['localised_while_wrong']} steps claimed localised more than "
                        f"{k.localised_error_bound_m} m from the truth")
    return {"kidnap": {"met": not failures, "failures": failures}}


def kidnap_section(record: RunRecord) -> dict[str, Any]:
    """``kidnap`` and ``expectations`` for the runs that have a teleport or a scenario asserting one."""
    scenario = record.parameters.get("scenario")
    expect = load_scenario(scenario).expect.kidnap if scenario else None
    if expect is None and not teleport_times(record):
        return {}
    kidnap = kidnap_metrics(record, relocalised_error_m=expect.relocalised_error_m if expect else 0.5,
                            error_bound_m=expect.localised_error_bound_m if expect else 1.0)
    out: dict[str, Any] = {"kidnap": kidnap}
    checked = expectations(record, kidnap)
    if checked is not None:
        out["expectations"] = checked
    return out


