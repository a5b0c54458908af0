"""What the page may ask, validated here (the server's side; the page's own checks are a courtesy).

Only these commands exist (no generic topic or service bridge):

=============  ==============================================  ====================================
``type``       fields                                          what the node does
=============  ==============================================  ====================================
``start``      ``method`` (METHODS), ``max_bites`` [1, 50],    a /feed goal with those and the
               ``preference`` [0, 1] (0 high comfort, 0.5      weights of the preference; with a
               Table II, 1 high efficiency), ``food``          food, first that food on the fork
               (FOODS; "" = what is on the fork)               (/sim/set_food: fake_hardware only)
``next_bite``  ``method``, ``preference`` (as ``start``)       a /feed goal of one bite
``stop``       (none)                                          /watchdog/estop (the arm stops and
                                                               stays stopped), then cancels the feed
``reset``      (none)                                          /watchdog/reset (refused while a
                                                               fault's cause remains)
=============  ==============================================  ====================================

A command is a JSON object; anything else, an unknown ``type`` or field, or a value out of its
bound is refused with a :class:`CommandError` that names the field.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from bite_transfer_core.geometry.foods import FOOD_TYPES

METHODS = ("ce", "comfort", "efficiency", "distance", "fixed")  # the feeding coordinator's (and planner's)
FOODS = ("",) + FOOD_TYPES  # "" = the food on the fork as it is
MAX_BITES = 50  # the Feed action's bound
MAX_COMMAND_BYTES = 1024  # a command is a few fields: anything longer is refused unread
# The preference slider's stops: Table III's regimes (evaluation/trials.REGIMES), (beta_E, beta_C, gamma_C).
PREFERENCE_STOPS = ((0.0, "high comfort", (0.1, 50.0, 50.0)),
                    (0.5, "comfort + efficiency (Table II)", (1.0, 10.0, 10.0)),
                    (1.0, "high efficiency", (10.0, 1.0, 1.0)))
FIELDS = {"start": {"type", "method", "max_bites", "preference", "food"}, "next_bite": {"type", "method", "preference"},
          "stop": {"type"}, "reset": {"type"}}


class CommandError(ValueError):
    """A refused command; the message names the field."""


@dataclass(frozen=True)
class Command:
    type: str
    method: str = "ce"
    max_bites: int = 0
    preference: float = 0.5
    food: str = ""

    @property
    def weights(self) -> tuple[float, float, float]:
        return preference_weights(self.preference)


def preference_weights(p: float) -> tuple[float, float, float]:
    """(beta_E, beta_C, gamma_C) at slider position ``p`` in [0, 1]: each weight interpolated
    geometrically between the two PREFERENCE_STOPS around ``p`` (the stops' weights exactly at them)."""
    if not (isinstance(p, (int, float)) and math.isfinite(p) and 0.0 <= p <= 1.0):
        raise CommandError(f"preference: must be a number in [0, 1], got {p!r}")
    for (p0, _, w0), (p1, _, w1) in zip(PREFERENCE_STOPS, PREFERENCE_STOPS[1:]):
        if p <= p1:
            s = (p - p0) / (p1 - p0)
            return tuple(float(a * (b / a) ** s) for a, b in zip(w0, w1))
    return PREFERENCE_STOPS[-1][2]


def preference_label(p: float) -> str:
    """The name of the nearest stop, for the page."""
    return min(PREFERENCE_STOPS, key=lambda stop: abs(stop[0] - p))[1]


def parse_command(obj) -> Command:
    """The Command of a decoded JSON object (CommandError naming the field otherwise)."""
    if not isinstance(obj, dict):
        raise CommandError("command: must be a JSON object")
    kind = obj.get("type")
    if kind not in FIELDS:
        raise CommandError(f"type: one of {', '.join(FIELDS)}, got {kind!r}")
    extra = set(obj) - FIELDS[kind]
    if extra:
        raise CommandError(f"{sorted(extra)[0]}: not a field of '{kind}'")
    if kind in ("stop", "reset"):
        return Command(kind)
    method = obj.get("method", "ce")
    if method not in METHODS:
        raise CommandError(f"method: one of {', '.join(METHODS)}, got {method!r}")
    preference = obj.get("preference", 0.5)
    if isinstance(preference, bool):
        raise CommandError(f"preference: must be a number in [0, 1], got {preference!r}")
    preference_weights(preference)  # (its bound)
    max_bites, food = 1, obj.get("food", "")
    if food not in FOODS:
        raise CommandError(f"food: one of {', '.join(FOODS[1:])} or \"\" (the food on the fork), got {food!r}")
    if kind == "start":
        max_bites = obj.get("max_bites", 5)
        if isinstance(max_bites, bool) or not isinstance(max_bites, int) or not 1 <= max_bites <= MAX_BITES:
            raise CommandError(f"max_bites: an integer in [1, {MAX_BITES}], got {max_bites!r}")
    return Command(kind, method, int(max_bites), float(preference), food)
