"""State encoding shared by every part (DESIGN.md, "State encoding").

A state is the behaviour digits of mechanisms 1..M as a string, e.g. ``"10"``:
mechanism 1 (rear) in behaviour 1, mechanism 2 (front) in behaviour 0. Its index
is the string read in base P, so for P = 2, M = 2 the order is 00, 01, 10, 11
(the paper's dec2bin order).
"""

from __future__ import annotations

from itertools import product

from host.errors import UsageError

DIGITS = "0123456789"


def all_states(mechanisms: int, behaviours: int = 2) -> list[str]:
    """Every state string in index order."""
    if not 1 <= behaviours <= 10:
        raise UsageError(f"{behaviours} behaviours per mechanism is not supported",
                         "use 2 to 10 behaviours")
    return ["".join(p) for p in product(DIGITS[:behaviours], repeat=mechanisms)]


def state_index(state: str, behaviours: int = 2) -> int:
    """Index of a state string: the string read in base ``behaviours``."""
    check_state(state, len(state), behaviours)
    return int(state, behaviours) if behaviours > 1 else 0


def state_from_index(index: int, mechanisms: int, behaviours: int = 2) -> str:
    """State string of an index (inverse of ``state_index``)."""
    if not 0 <= index < behaviours**mechanisms:
        raise UsageError(f"state index {index} is out of range for {mechanisms} mechanisms",
                         f"use 0..{behaviours**mechanisms - 1}")
    digits = []
    for _ in range(mechanisms):
        index, d = divmod(index, behaviours)
        digits.append(DIGITS[d])
    return "".join(reversed(digits))


def check_state(state: str, mechanisms: int, behaviours: int = 2) -> str:
    """Return ``state`` if it is a valid state string, else raise a UsageError."""
    allowed = DIGITS[:behaviours]
    if len(state) != mechanisms or any(c not in allowed for c in state):
        example = allowed[-1] + allowed[0] * (mechanisms - 1)
        raise UsageError(
            f"'{state}' is not a state of a robot with {mechanisms} mechanisms "
            f"and {behaviours} behaviours",
            f"a state has one digit 0..{behaviours - 1} per mechanism, e.g. '{example}'",
        )
    return state


def check_circuit(states: list[str], text: str) -> list[str]:
    """``states`` (parsed from ``text``) if they are a gait: 2 or more distinct states."""
    if len(set(states)) != len(states) or len(states) < 2:
        raise UsageError(f"{text} is not a circuit: it needs 2 or more distinct states, the "
                         "first not repeated at the end", "e.g. 10,11,01")
    return states


def parse_states(text: str, mechanisms: int, behaviours: int = 2) -> list[str]:
    """Parse a comma-separated gait like ``10,11,01`` into checked state strings."""
    parts = [p.strip() for p in text.split(",") if p.strip()]
    if not parts:
        raise UsageError("the gait names no state",
                         "give states separated by commas, e.g. 10,11,01")
    return [check_state(p, mechanisms, behaviours) for p in parts]
