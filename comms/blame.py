"""Blaming the scenario: an exception of its code, re-raised as :class:`ScenarioFailed`.

Every call of a scenario's world and agents runs inside a :class:`Blame` (a tick makes a
dozen), so it is compiled with the runtime's hot modules (:mod:`experiments.native`).
"""

from __future__ import annotations

from comms.errors import DecoynetError, ScenarioFailed


class Blame:
    """A context that re-raises an exception of the code inside it as the scenario's
    (:class:`ScenarioFailed`), naming ``function``: ``with blame_step: world.step(...)``.
    Reusable, and nearly free on the hot path."""

    __slots__ = ("function", "scenario")

    def __init__(self, scenario: str, function: str) -> None:
        self.scenario, self.function = scenario, function

    def __enter__(self) -> None:
        return None

    def __exit__(self, kind: type[BaseException] | None, error: BaseException | None,
                 tb: object) -> None:
        if isinstance(error, Exception) and not isinstance(error, DecoynetError):
            raise ScenarioFailed(self.scenario, self.function, error) from error
