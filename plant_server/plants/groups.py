"""Channel groups: a plant with several pantographs (one FE catenary, a train's pantographs)
gives each its own share of the measurement and control vectors, so that each can have its
own controller (issue #27; protocol/SPEC.md says how a controller joins a group).

The contract, for plants and for everything that reads a run:

- a grouped plant's channel names are `GROUP.NAME` (`lead.contact_force`, `trail.force`):
  `qualified(group, name)` builds one, `split_qualified(full)` takes it apart; a group name
  is a short identifier without a dot (`check_group_name`);
- `plant.groups` (the `HasGroups` capability, asked with `isinstance`) lists one
  `ChannelGroup` per pantograph: its name, the indices of its measurements and controls in
  the plant's vectors, and `model`, the description a single-pantograph plant of that
  pantograph would give in `describe()` (what a model-based controller designs itself from);
- a plant without `groups` is one group: every channel, `describe()` as the model.
"""
from __future__ import annotations

import re
from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

__all__ = ["ChannelGroup", "HasGroups", "GROUP_SEPARATOR", "qualified", "split_qualified", "check_group_name"]

GROUP_SEPARATOR = "."
_GROUP_NAME = re.compile(r"[A-Za-z][A-Za-z0-9_-]{0,31}")


@dataclass(frozen=True)
class ChannelGroup:
    """One pantograph's channels in a grouped plant: indices into `plant.measurements` and
    `plant.controls`, in the order its controller sees them, and its own model description."""

    name: str
    measurements: tuple[int, ...]
    controls: tuple[int, ...]
    model: dict = field(default_factory=dict, compare=False)


@runtime_checkable
class HasGroups(Protocol):
    """A plant whose channels belong to named groups (one per pantograph)."""

    groups: tuple[ChannelGroup, ...]


def qualified(group: str, name: str) -> str:
    """`lead`, `contact_force` -> `lead.contact_force`."""
    return f"{group}{GROUP_SEPARATOR}{name}"


def split_qualified(full: str) -> tuple[str | None, str]:
    """`lead.contact_force` -> ("lead", "contact_force"); a name without a group -> (None, name)."""
    group, sep, name = full.partition(GROUP_SEPARATOR)
    return (group, name) if sep and group and name else (None, full)


def check_group_name(name) -> str | None:
    """Why `name` cannot name a group (None when it can): it becomes a prefix of trace columns,
    a HELLO field and a command-line argument."""
    if not isinstance(name, str) or not _GROUP_NAME.fullmatch(name):
        return (f"a group (pantograph) name must be a letter followed by up to 31 letters, digits, '_' or '-', "
                f"got {name!r}")
    return None
