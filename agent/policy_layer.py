"""The base of the run-time layers over a policy (``agent.aim_offset``, ``agent.approach_brake``,
``agent.pid_search``): each wraps anything with ``reset()`` and ``act(stack)`` and is one itself."""

from __future__ import annotations

from typing import Any


class PolicyLayer:
    """Holds ``policy``; ``reset()`` resets it; other attributes are the wrapped policy's (a DDPG's
    ``metadata``, its action scale, and ``agent``, for the value error), so a layer is transparent
    to ``chase eval`` / ``fly``. Subclasses define ``act`` (and extend ``reset`` for their own state)."""

    def __init__(self, policy: Any) -> None:
        self.policy = policy

    def __getattr__(self, name: str) -> Any:
        if name == "policy":  # not set yet (e.g. while unpickling): no recursion
            raise AttributeError(name)
        return getattr(self.policy, name)

    def reset(self) -> None:
        self.policy.reset()
