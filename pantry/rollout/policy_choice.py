"""The policy a rollout names (conf/policy/), built from the modules that define them.

Above policies.py, verified.py and lookahead.py (the last two build on the first), so that
none of them imports another one back.
"""

from __future__ import annotations

from pantry.rollout.lookahead import LookaheadPolicy
from pantry.rollout.policies import (
    ExpertPolicy,
    MaskedPolicy,
    ModelPolicy,
    ModelScorer,
    OrderedPolicy,
    Policy,
    RandomPolicy,
)
from pantry.rollout.verified import VerifiedPolicy


def make_policy(name: str, scorer: ModelScorer | None = None) -> Policy:
    """The policy called `name` (conf/policy/); model policies need a scorer."""
    if name == "expert":
        return ExpertPolicy()
    if name == "random":
        return RandomPolicy()
    if scorer is None:
        raise ValueError(f"policy {name!r} needs a trained model")
    if name == "model":
        return ModelPolicy(scorer)
    if name == "masked":
        return MaskedPolicy(scorer)
    if name == "ordered":
        return OrderedPolicy(scorer)
    if name == "verified":
        return VerifiedPolicy(scorer)
    if name == "lookahead":
        return LookaheadPolicy(scorer)
    raise ValueError(f"unknown policy {name!r}")
