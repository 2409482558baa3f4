"""Which robot of the fleet: one small type, so that counting from 0 inside and from 1 outside meets in one place."""

from __future__ import annotations


class RobotId(int):
    """A robot of the fleet. As an int it is the robot's place in every per-robot list (0, 1, ...); files and
    messages name it by its :attr:`number` (1, 2, ...), made and read back only at those boundaries."""

    __slots__ = ()

    @classmethod
    def numbered(cls, number: int) -> "RobotId":
        """The robot a file or a message calls ``number``."""
        return cls(number - 1)

    @property
    def number(self) -> int:
        """The robot's number in files and messages."""
        return int(self) + 1

    @property
    def name(self) -> str:
        """``robot 1``, ``robot 2``, ...: the robot in a message."""
        return f"robot {self.number}"

    def __repr__(self) -> str:
        return f"RobotId({int(self)})"


def fleet(count: int) -> tuple[RobotId, ...]:
    """Every robot of a fleet of ``count``, in order."""
    return tuple(RobotId(k) for k in range(count))
