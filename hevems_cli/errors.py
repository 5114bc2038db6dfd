"""Errors a user can act on: each prints as one line naming the file, field and value."""


class HevError(Exception):
    """Base class: bad input or an impossible request. The CLI prints `hev STAGE: error: MSG`."""


class InputError(HevError):
    """A file or a field in it is unusable."""


class InfeasibleCycleError(HevError):
    """The powertrain cannot follow the cycle at some steps (demand beyond engine + battery)."""

    def __init__(self, cycle: str, rows: list[tuple[float, float, float, float]]):
        self.cycle = cycle
        self.rows = rows  # (time_s, speed_mps, demand_w, deliverable_w)
        shown = "; ".join(
            f"t={t:.0f} s v={v * 3.6:.1f} km/h demand={d / 1000:.1f} kW deliverable={m / 1000:.1f} kW"
            for t, v, d, m in rows[:5]
        )
        more = f" (+{len(rows) - 5} more)" if len(rows) > 5 else ""
        super().__init__(
            f"cycle '{cycle}' is infeasible for this powertrain at {len(rows)} step(s): {shown}{more}; "
            "set problem.trace_miss=true to clip the demand and count the misses"
        )
