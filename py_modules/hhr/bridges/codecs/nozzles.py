"""The inkjet robot's nozzle row as a one-axis gantry (thesis appendix A).

A Xaar 128 head has 128 nozzles in a row 17.4 mm long. The spray planner
treats the row like the single-axis robot's gantry: GANTRY_CMD says where
along the row to spray (from its centre), VALVE_SCHEDULE says when. The
bridge turns the two into a schedule of nozzle masks: from each time on, the
nozzles within half the spray width of the commanded position fire while the
"valve" is open. Plain functions over numbers; no I/O.
"""
from __future__ import annotations

import bisect

NOZZLES = 128
ROW_M = 17.4e-3
PITCH_M = ROW_M / (NOZZLES - 1)  # 137 um: the first and last nozzle are 17.4 mm apart


def nozzle_pos_m(i: int) -> float:
    """Position of nozzle i along the row from its centre, m."""
    return (i - (NOZZLES - 1) / 2.0) * PITCH_M


def nozzles_at(pos_m: float, width_m: float) -> list[int]:
    """Nozzles within width_m / 2 of pos_m (at least the nearest one if pos_m is on the row)."""
    half = max(width_m, PITCH_M) / 2.0
    lo = (pos_m - half) / PITCH_M + (NOZZLES - 1) / 2.0
    hi = (pos_m + half) / PITCH_M + (NOZZLES - 1) / 2.0
    first, last = max(0, int(-(-lo // 1))), min(NOZZLES - 1, int(hi // 1))
    if first > last:
        nearest = round(pos_m / PITCH_M + (NOZZLES - 1) / 2.0)
        return [nearest] if 0 <= nearest < NOZZLES and abs(nozzle_pos_m(nearest) - pos_m) <= half else []
    return list(range(first, last + 1))


def valve_state_at(events: list[tuple[int, bool]], t: int, before: bool) -> bool:
    """State at time t of a sorted list of (time, open) events; ``before`` ahead of the first."""
    k = bisect.bisect_right([e[0] for e in events], t)
    return events[k - 1][1] if k else before


def mask_events(now_us: int, valve_events: list[tuple[int, bool]], valve_before: bool,
                prev_pos_m: float, pos_m: float, arrive_us: int, width_m: float,
                max_events: int = 7) -> list[tuple[int, list[int]]]:
    """The nozzle sets from now_us on: (time, nozzles) at each change, earliest max_events.

    valve_events: sorted (time, open) of the current valve schedule; the
    carriage "is" at prev_pos_m until arrive_us, at pos_m from then on (the
    row has no inertia: the selection jumps).
    """
    times = sorted({now_us, *(t for t, _ in valve_events if t > now_us), *([arrive_us] if arrive_us > now_us else [])})
    out: list[tuple[int, list[int]]] = []
    for t in times:
        on = valve_state_at(valve_events, t, valve_before)
        nz = nozzles_at(pos_m if t >= arrive_us else prev_pos_m, width_m) if on else []
        if not out or out[-1][1] != nz:
            out.append((t, nz))
    return out[:max_events]
