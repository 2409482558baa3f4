"""Several robots on one print: the walls partitioned between them, their moves in blocks, and the schedule.

islands, junctions -> partition (who prints what); blocks (every robot's
moves, cut where it may wait); order (layer order and step between blocks),
timeline, separation -> schedule (every block on the shared clock).
"""

from .blocks import Block, plan_moves
from .junctions import FleetShape
from .order import BlockRef, resting_order, step_order
from .partition import Junction, Partition, partition
from .schedule import AddedWait, Schedule, schedule
from .separation import Shapes

__all__ = ["Block", "plan_moves", "FleetShape", "BlockRef", "resting_order", "step_order", "Junction", "Partition",
           "partition", "AddedWait", "Schedule", "schedule", "Shapes"]
