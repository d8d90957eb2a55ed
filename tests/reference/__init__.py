"""An independent, loop-per-object reference of DESIGN.md sections 2-3, for tests and benchmarks.

`world`: validity, surrounded, free, legality of a move. `expert`: labels
(with surrounds / blocks / must_move), the move choice, both intermediate-pose
strategies and the solve loop. `generator`: a plain sampler and state
generator. Written from the design document without pantry's code, in pure
Python; it imports nothing from pantry, so a bug there cannot hide here.

    from tests.reference import RefState, analyse
    labels = analyse(RefState.of(scene.sizes, scene.pos, scene.goal)).labels
"""

from tests.reference.expert import (
    INTERMEDIATE,
    LEAVE,
    TARGET,
    RefAnalysis,
    RefExpertStuck,
    RefMove,
    RefNoIntermediatePose,
    analyse,
    choose,
    expert_move,
    intermediate_pose,
    qualifies,
    solve,
)
from tests.reference.generator import RefWorld, generate, sample_configuration, sample_scene
from tests.reference.world import (
    RefState,
    RefTable,
    boxes,
    configuration_problem,
    is_free,
    is_surrounded,
    move_problem,
    surrounded_list,
)

__all__ = [
    "INTERMEDIATE",
    "LEAVE",
    "TARGET",
    "RefAnalysis",
    "RefExpertStuck",
    "RefMove",
    "RefNoIntermediatePose",
    "RefState",
    "RefTable",
    "RefWorld",
    "analyse",
    "boxes",
    "choose",
    "configuration_problem",
    "expert_move",
    "generate",
    "intermediate_pose",
    "is_free",
    "is_surrounded",
    "move_problem",
    "qualifies",
    "sample_configuration",
    "sample_scene",
    "solve",
    "surrounded_list",
]
