"""The four discrete ObjectNav actions (§4.2), in habitat-lab's order.

``STOP`` ends the episode, ``FORWARD`` moves ``AgentConfig.forward_step`` (0.25 m) along the
heading, ``LEFT``/``RIGHT`` turn in place by ``AgentConfig.turn_deg`` (30°). In the world frame of
:mod:`common.world.scene` (yaw from +x towards +y) a ``LEFT`` turn increases the yaw. What each
action does physically, with noise, is :class:`common.world.sim.noise.ActuationModel`.
"""

from __future__ import annotations

from enum import IntEnum


class Action(IntEnum):
    """Discrete action; the integer values are habitat-lab's (stop, move_forward, turn_left,
    turn_right) and are the policy's output indices."""

    STOP = 0
    FORWARD = 1
    LEFT = 2
    RIGHT = 3


#: Accepted spellings (lower case, ``-``/space folded to ``_``) of each action.
_ALIASES: dict[str, Action] = {
    "stop": Action.STOP,
    "forward": Action.FORWARD,
    "move_forward": Action.FORWARD,
    "left": Action.LEFT,
    "turn_left": Action.LEFT,
    "right": Action.RIGHT,
    "turn_right": Action.RIGHT,
}


def _valid() -> str:
    names = ", ".join(repr(k) for k in _ALIASES)
    ints = ", ".join(f"{int(a)} ({a.name})" for a in Action)
    return f"valid actions are Action members, the integers {ints}, or the names {names}"


def parse_action(a: Action | int | str) -> Action:
    """An :class:`Action` from an Action, an int (0–3, also numpy ints) or a name
    (``"forward"``, ``"move_forward"``, ``"turn_left"``, ``"LEFT"``, …).

    Raises ``ValueError`` naming the bad value and the valid ones; ``bool`` and float are
    rejected rather than silently truncated.
    """
    if isinstance(a, Action):
        return a
    if isinstance(a, str):
        key = a.strip().lower().replace("-", "_").replace(" ", "_")
        if key in _ALIASES:
            return _ALIASES[key]
        raise ValueError(f"unknown action name {a!r}; {_valid()}")
    if isinstance(a, bool):
        raise ValueError(f"action must not be a bool, got {a!r}; {_valid()}")
    if hasattr(a, "__index__"):  # int and numpy integers, not floats
        i = a.__index__()
        try:
            return Action(i)
        except ValueError:
            raise ValueError(f"action index {i} out of range; {_valid()}") from None
    raise ValueError(f"cannot interpret {a!r} (type {type(a).__name__}) as an action; {_valid()}")
