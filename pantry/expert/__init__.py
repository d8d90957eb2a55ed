"""pantry.expert: the labelling planner of DESIGN.md section 3."""

from pantry.expert.intermediate import NoIntermediatePose, intermediate_pose
from pantry.expert.labels import Analysis, analyse, label_state
from pantry.expert.planner import Move, Step, choose_node, expert_move, solve

__all__ = [
    "Analysis",
    "Move",
    "NoIntermediatePose",
    "Step",
    "analyse",
    "choose_node",
    "expert_move",
    "intermediate_pose",
    "label_state",
    "solve",
]
