"""The invariant checker: every invariant of docs/architecture.md verified on a sampled plan, one module each."""

from .checker import check_plan
from .feed import design_filament, total_filament
from .report import INVARIANTS, CheckParams, CheckReport, Violation, check_params, declared_overlap
from .separation import closest_approach, pair_gaps

__all__ = ["check_plan", "design_filament", "total_filament", "INVARIANTS", "CheckParams", "CheckReport", "Violation",
           "check_params", "declared_overlap", "closest_approach", "pair_gaps"]
