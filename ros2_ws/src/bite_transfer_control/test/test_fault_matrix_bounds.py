"""fault_matrix.bound_of: a row whose stop waits out a stream timeout moves its bound with the
timeout a graph sets; the others keep theirs (no rclpy, no graph)."""

from __future__ import annotations

import pytest
from bite_transfer_control import admittance_params, watchdog_params
from bite_transfer_control.ros import fault_matrix as fm


def row(name: str) -> fm.Row:
    return next(r for r in fm.ROWS if r.name == name)


def test_the_defaults_are_the_nodes_own():
    default = next(p.default for p in admittance_params.SCHEMA if p.name == "watchdog_timeout")
    ft = next(p.default for p in watchdog_params.SCHEMA if p.name == "ft_timeout")
    assert fm.DEFAULT_TIMEOUTS == {"admittance_controller.watchdog_timeout": default, "watchdog.ft_timeout": ft}
    assert all(r.timeout in fm.DEFAULT_TIMEOUTS for r in fm.ROWS if r.timeout)


def test_longer_timeouts_move_only_the_bounds_of_the_stops_that_wait_them_out():
    longer = {"admittance_controller.watchdog_timeout": 0.2, "watchdog.ft_timeout": 0.3}
    assert fm.bound_of(row("watchdog_killed"), longer) == pytest.approx(fm.BOUND + 0.15)
    assert fm.bound_of(row("ft_freeze"), longer) == pytest.approx(fm.BOUND + 0.25)  # the freeze window
    assert fm.bound_of(row("watchdog_killed"), {}) == fm.BOUND
    assert fm.bound_of(row("watchdog_killed")) == fm.BOUND
    for r in fm.ROWS:
        if r.name not in ("watchdog_killed", "ft_freeze"):
            assert fm.bound_of(r, longer) == r.bound
    # a shorter timeout never tightens the bound below the row's own
    assert fm.bound_of(row("watchdog_killed"), {"admittance_controller.watchdog_timeout": 0.01}) == fm.BOUND
