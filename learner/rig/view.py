"""What ``lgpc rig status``/``watch``/``run`` print: the loop's state and a result, as plain lines."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from protocol.messages import Status
    from protocol.results import EvaluationResult, TimingStats

LINES = ("top", "bottom", "left", "right")


def timing_line(timing: TimingStats | None) -> str:
    """Lateness and compute percentiles, missed deadlines and late samples of a timing block."""
    if timing is None or timing.ticks == 0:
        return "no ticks yet"
    return (
        f"{timing.ticks} ticks ({timing.clock} clock), lateness p50 {timing.lateness_p50_us:.0f} us, "
        f"p99.9 {timing.lateness_p999_us:.0f} us, max {timing.lateness_max_us:.0f} us; "
        f"compute p99 {timing.compute_p99_us:.0f} us; missed {timing.missed_deadlines}, "
        f"late samples {timing.late_samples}"
    )


def baseline_text(status: Status) -> str:
    """The current baseline's result id and its age, or "" without one."""
    if status.baseline_id is None:
        return ""
    if status.baseline_age_s is None:
        return status.baseline_id
    return f"{status.baseline_id}, {_age(status.baseline_age_s)} old"


def _age(seconds: float) -> str:
    if seconds < 120:
        return f"{seconds:.0f} s"
    if seconds < 7200:
        return f"{seconds / 60:.0f} min"
    return f"{seconds / 3600:.1f} h"


def _whose(status: Status) -> str:
    return f" ({status.last_window_eval_id})" if status.last_window_eval_id else ""


def status_lines(status: Status, endpoint: str) -> list[str]:
    """Everything ``lgpc rig status`` says about a loop."""
    lines = [
        f"loop {endpoint}: {status.state}"
        + (f" ({status.phase})" if status.phase else "")
        + f", up {status.uptime_s:.0f} s, {status.clock} clock, "
        + ("real-time" if status.realtime_granted else "not real-time"),
        f"lease: {status.lease_holder or 'free'}",
        f"running: {status.running or '-'}; queued: {', '.join(status.queued) or '-'}; "
        f"unacknowledged results: {len(status.unacked)}",
        f"baseline: {baseline_text(status) or 'none (a law needs one: `lgpc rig run --baseline`)'}",
    ]
    if status.fault_reason or status.state == "FAULT":
        lines.append(f"FAULT: {status.fault_reason or 'no reason given'}; fix it, then `lgpc rig reset`")
    lines.append(f"last window{_whose(status)}: {timing_line(status.last_window_timing)}")
    lines.append(f"window ticks since start: {timing_line(status.window_timing)}")
    lines.append(f"all ticks since start: {timing_line(status.run_timing)}")
    return lines


def status_table(status: Status, endpoint: str) -> Any:
    """A rich table of the status (``lgpc rig watch``)."""
    from rich.table import Table

    table = Table(title=f"lgpc loop {endpoint}", show_header=False, expand=False)
    table.add_column("what", style="bold")
    table.add_column("value")
    state = status.state + (f" ({status.phase})" if status.phase else "")
    table.add_row("state", f"[red]{state}[/red]" if status.state == "FAULT" else state)
    if status.fault_reason:
        table.add_row("fault", status.fault_reason)
    table.add_row("lease", status.lease_holder or "free")
    table.add_row("running", status.running or "-")
    table.add_row("queued", ", ".join(status.queued) or "-")
    table.add_row("unacknowledged", str(len(status.unacked)))
    table.add_row("baseline", baseline_text(status) or "none")
    table.add_row("uptime", f"{status.uptime_s:.0f} s, {status.ticks} ticks")
    table.add_row(f"last window{_whose(status)}", timing_line(status.last_window_timing))
    table.add_row("window timing", timing_line(status.window_timing))
    table.add_row("all ticks", timing_line(status.run_timing))
    return table


def result_lines(result: EvaluationResult) -> list[str]:
    """J, duty per line, timing, validity and the trace of one result."""
    head = f"J = {result.j:.4f}" if result.j is not None else f"mean Cp = {result.mean_cp:.4f}"
    lines = [
        f"{head} ({result.kind}, {result.window_s:g} s window, mean Cp {result.mean_cp:.4f}, "
        f"baseline mean Cp {_number(result.baseline_mean_cp)})",
        "duty: "
        + ", ".join(f"{name} {100 * d:.1f} %" for name, d in zip(LINES, result.duty_cycle, strict=True))
        + "; switches: "
        + ", ".join(str(n) for n in result.switch_count),
        f"timing: {timing_line(result.timing)}",
        "valid" if result.valid else "INVALID: " + "; ".join(result.invalid_reasons),
        f"trace: {result.trace_ref or 'none (give --trace to keep one)'}",
    ]
    return lines


def _number(value: float | None) -> str:
    return "-" if value is None else f"{value:.4f}"
