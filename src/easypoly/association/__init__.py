"""Association: matchers on (D, T) cost matrices and on sparse pairs, one frame's cascade.

Costs are ``1 - similarity`` (so in [0, 2] for GIoU); ``inf``/``NaN`` mean *may not pair*.
Modules: :mod:`~easypoly.association.matchers` (dense matchers, py-motmetrics semantics),
:mod:`~easypoly.association.solve` (the optimal assignment on sparse pairs that every optimal
matcher runs), :mod:`~easypoly.association.pairs` (matchers on sparse pairs),
:mod:`~easypoly.association.cost` (one stage: gated pair costs and its matcher) and
:mod:`~easypoly.association.cascade` (stage 1, stage 2, low-score stage).
"""

from easypoly.association.cascade import Cascade, CascadeResult
from easypoly.association.cost import AssociationStage, Pairs
from easypoly.association.matchers import (
    MATCHERS,
    Matcher,
    MatchResult,
    dto,
    dto_slice,
    get_matcher,
    greedy,
    hungarian,
    mnn,
    register_matcher,
)
from easypoly.association.pairs import PairMatcher, PerClassMatcher, pair_matcher
from easypoly.association.solve import assign_pairs

__all__ = [
    "MATCHERS",
    "AssociationStage",
    "Cascade",
    "CascadeResult",
    "MatchResult",
    "Matcher",
    "PairMatcher",
    "Pairs",
    "PerClassMatcher",
    "assign_pairs",
    "dto",
    "dto_slice",
    "get_matcher",
    "greedy",
    "hungarian",
    "mnn",
    "pair_matcher",
    "register_matcher",
]
