"""The key layout of a run: the one place where Zenoh key expressions are built.

Every key starts with ``decoynet/v1/<run>/``, so two runs on one network never hear each
other, and a breaking change of the layout is a new version:

==========================================  ==================================  ===========
key                                         message                             publisher
==========================================  ==================================  ===========
``decoynet/v1/<run>/world/info``            :class:`~comms.messages.Info`       world
``decoynet/v1/<run>/world/control``         ``Start``, ``EpisodeEnd``,          world
                                            ``Shutdown``
``decoynet/v1/<run>/world/obs/<i>``         ``Observation`` for agent i         world
``decoynet/v1/<run>/agent/<i>/state``       ``AgentState`` of agent i           agent i
``decoynet/v1/<run>/agent/<i>/action``      ``Action`` of agent i               agent i
``decoynet/v1/<run>/alive/world``           liveliness token                    world
``decoynet/v1/<run>/alive/agent/<i>``       liveliness token: subscribed        agent i
``decoynet/v1/<run>/ready/agent/<i>``       liveliness token: saw its peers     agent i
==========================================  ==================================  ===========
"""

from __future__ import annotations

import functools
import re
from dataclasses import dataclass, field

from comms.errors import UsageError

PREFIX = "decoynet/v1"
_RUN_ID = re.compile(r"^[A-Za-z0-9_.-]{1,64}$")


def check_run_id(run: str) -> str:
    """Return ``run`` if it is a valid run id (letters, digits, ``_.-``; 1–64 chars)."""
    if not _RUN_ID.match(run):
        raise UsageError(
            f"run id must be 1-64 characters of letters, digits, '_', '.', '-'; got {run!r}"
        )
    return run


#: How many keys' agents a :class:`Keys` keeps.
AGENTS_KEPT = 1 << 12


@dataclass(frozen=True, slots=True)
class Keys:
    """Every key expression of one run."""

    run: str
    #: ``decoynet/v1/<run>``.
    root: str = field(init=False, repr=False, compare=False)
    #: :meth:`agent_of` of the keys asked (a run's processes ask it of a few keys many
    #: times), up to :data:`AGENTS_KEPT` of them.
    _agents: dict[str, int | None] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        check_run_id(self.run)
        object.__setattr__(self, "root", f"{PREFIX}/{self.run}")
        object.__setattr__(self, "_agents", {})

    @property
    def everything(self) -> str:
        """Every message and token of the run (for watchers)."""
        return f"{self.root}/**"

    @property
    def info(self) -> str:
        return f"{self.root}/world/info"

    @property
    def control(self) -> str:
        return f"{self.root}/world/control"

    def obs(self, agent: int) -> str:
        return f"{self.root}/world/obs/{agent}"

    @property
    def world_all(self) -> str:
        """Everything the world publishes."""
        return f"{self.root}/world/**"

    def state(self, agent: int) -> str:
        return f"{self.root}/agent/{agent}/state"

    @property
    def states(self) -> str:
        return f"{self.root}/agent/*/state"

    def action(self, agent: int) -> str:
        return f"{self.root}/agent/{agent}/action"

    @property
    def actions(self) -> str:
        return f"{self.root}/agent/*/action"

    def link_report(self, agent: int) -> str:
        return f"{self.root}/agent/{agent}/links"

    @property
    def link_reports(self) -> str:
        return f"{self.root}/agent/*/links"

    @property
    def alive_world(self) -> str:
        return f"{self.root}/alive/world"

    def alive_agent(self, agent: int) -> str:
        return f"{self.root}/alive/agent/{agent}"

    @property
    def alive_agents(self) -> str:
        return f"{self.root}/alive/agent/*"

    def ready_agent(self, agent: int) -> str:
        return f"{self.root}/ready/agent/{agent}"

    @property
    def ready_agents(self) -> str:
        return f"{self.root}/ready/agent/*"

    @staticmethod
    def any_world() -> str:
        """The world token of every run (to tell an agent of one run that it reached
        another's world)."""
        return f"{PREFIX}/*/alive/world"

    @staticmethod
    def run_of(key: str) -> str | None:
        """The run id in a key of the layout, else None."""
        head = PREFIX + "/"
        return key[len(head):].split("/", 1)[0] if key.startswith(head) else None

    def agent_of(self, key: str) -> int | None:
        """The agent index in an ``agent/<i>/…``, ``obs/<i>`` or token key, else None."""
        known = self._agents.get(key, -1)
        if known != -1:
            return known
        if len(self._agents) >= AGENTS_KEPT:  # keys of every kind, from anyone
            self._agents.clear()
        idx = self._agents[key] = _agent_of(self.root, key)
        return idx


def _agent_of(root: str, key: str) -> int | None:
    """:meth:`Keys.agent_of`, worked out."""
    tail = key[len(root) + 1 :] if key.startswith(root + "/") else ""
    parts = tail.split("/")
    for i, part in enumerate(parts[:-1]):
        if part in ("agent", "obs") and parts[i + 1].isdigit():
            return int(parts[i + 1])
    return None


@functools.lru_cache(maxsize=1 << 16)
def key_matches(expr: str, key: str) -> bool:
    """Whether ``key`` matches the key expression ``expr``.

    ``*`` matches exactly one chunk and ``**`` zero or more chunks, as in Zenoh. A run uses
    a few hundred keys, so the answers are cached.
    """
    return _match(expr.split("/"), key.split("/"))


def _match(expr: list[str], key: list[str]) -> bool:
    if not expr:
        return not key
    head, rest = expr[0], expr[1:]
    if head == "**":
        return any(_match(rest, key[i:]) for i in range(len(key) + 1))
    if not key:
        return False
    return (head == "*" or head == key[0]) and _match(rest, key[1:])
