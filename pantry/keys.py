"""Every name that crosses a file boundary, defined once.

Parquet columns, label codes, file names, MCAP topics and Rerun entity paths live
here so that writers and readers can never disagree about a spelling.
"""

from __future__ import annotations

# --- label codes (the paper's order; DESIGN.md section 3) ---------------------
TARGET = 0  # move the object to its goal now
LEAVE = 1  # leave it standing
INTERMEDIATE = 2  # move it out of the way
LABEL_NAMES = ("target", "leave", "intermediate")
N_CLASSES = len(LABEL_NAMES)

# --- dataset files and schema (DESIGN.md section 4) ---------------------------
# Version 3: one folder per table (data/nodes/, data/graphs/), so that any tool that opens a
# folder of Parquet files gets one table whole. Version 2 kept both tables side by side in
# data/, version 1 everything at the top; readers refuse both with the command that converts.
SCHEMA_VERSION = 3
READABLE_SCHEMA_VERSIONS = (3,)
SCHEMA_VERSION_KEY = b"pantry.schema_version"
DATA_DIR = "data"
META_DIR = "meta"
NODES_DIR = "data/nodes"  # the nodes table: every *.parquet file here, in name order
GRAPHS_DIR = "data/graphs"  # the graphs table, likewise
NODES_FILE = "data/nodes/nodes-00000.parquet"  # the one file `pantry generate` writes per table
GRAPHS_FILE = "data/graphs/graphs-00000.parquet"
INFO_FILE = "meta/info.json"
CARD_FILE = "README.md"  # the dataset card: Hugging Face `configs:` for the nodes and graphs tables
OLD_LAYOUTS = {  # schema version -> where it kept nodes, graphs and info.json
    1: ("nodes.parquet", "graphs.parquet", "info.json"),
    2: ("data/nodes.parquet", "data/graphs.parquet", "meta/info.json"),
}
CONFIG_NODES = "nodes"  # dataset-card config names (datasets.load_dataset(folder, CONFIG_NODES))
CONFIG_GRAPHS = "graphs"
ACTION_KIND_NAMES = {TARGET: "target", INTERMEDIATE: "intermediate"}  # action_kind codes
# Parquet field metadata keys (the same facts as info.json's `features`).
FIELD_UNIT = b"unit"
FIELD_MEANING = b"meaning"
FIELD_CLASSES = b"classes"

GRAPH_ID = "graph_id"
EPISODE_ID = "episode_id"
STEP = "step"
NODE = "node"
OBJECT_TYPE = "object_type"
SIZE = ("size_x", "size_y", "size_z")
POS = ("pos_x", "pos_y", "pos_z")
GOAL = ("goal_x", "goal_y", "goal_z")
LABEL = "label"
N_OBJECTS = "n_objects"
ACTION_NODE = "action_node"
ACTION_KIND = "action_kind"
DEST = ("dest_x", "dest_y", "dest_z")
# The constants of a scene's world that a model may take as inputs (model=learned), in the
# order they follow the node features: the work area (grown for the scene's object count),
# the staging strip behind it, the sampler's gap and the gripper clearance (metres).
WORLD_FEATURES = ("width", "depth", "staging_depth", "min_gap", "gripper_clearance")

# --- run files (DESIGN.md section 7) ------------------------------------------
CHECKPOINT_FILE = "checkpoint.pt"
METRICS_PARQUET = "metrics.parquet"
METRICS_JSON = "metrics.json"
CONFIG_YAML = "config.yaml"
PROVENANCE_FILE = "provenance.json"  # who made an output: command, overrides, experiment, git commit
EPOCH_CURVE_CSV = "accuracy_per_epoch.csv"  # metrics.parquet's accuracy and loss per epoch, for `dvc plots`
OBJECT_COUNT_CSV = "accuracy_per_object_count.csv"  # an evaluation's accuracy per object count
ROLLOUT_SUCCESS_CSV = "rollout_success_per_object_count.csv"
EVALUATION_FILE = "evaluation.parquet"
ROLLOUT_MCAP = "rollouts.mcap"
EPISODES_FILE = "episodes.parquet"
RESULTS_FILE = "results.parquet"
ROLLOUTS_FILE = "rollouts.parquet"  # the report's rollout table
REPORT_FILE = "REPORT.md"
CURVE_DIR = "curve"  # profile=beyond's learning-curve runs under OUT; the report reads only its table
LEARNING_CURVE_FILE = "learning_curve.parquet"  # OUT/curve/: accuracy per model, training-set size, count
WORLDS_DIR = (
    "worlds"  # profile=beyond's unseen worlds under OUT (and data_root); the report reads its own table
)
REFERENCE_DIR = "reference"  # profile=beyond's rule-based reference under OUT: the decision tree's scores
TREE_TABLE = "tree.parquet"  # OUT/reference/: one row per scored dataset (world '' = the evaluation data)
TREE_INFO = "tree.json"  # OUT/reference/: the fitted tree's size, training nodes and seconds, its inputs
WORLD_LABELS = "labels.json"  # OUT/worlds/<world>/: how the variant changes the expert's labels
REPORT_INPUTS = "report_inputs.sha256"  # reproduce: what its report read (an unchanged one is kept)
TRAIN_RRD = "train.rrd"
MANIFEST_FILE = ".pantry-output.json"  # in every output folder: stage, config, files (pantry/outputs.py)
SPLIT_FILE = "split.parquet"  # a run's split membership: one row per state of its training data
SPLIT_DATASET = "dataset"  # split.parquet: the dataset path as the run's config names it
SPLIT = "split"  # split.parquet and metrics.parquet: train, test or val
SPLIT_NAMES = ("train", "test", "val")

# --- metrics: metrics.parquet (per epoch and split), evaluation.parquet, metrics.json ---
EPOCH = "epoch"
LOSS = "loss"  # mean cross-entropy over the split's nodes
ACCURACY = "accuracy"  # share of nodes whose argmax class is the expert's label
RECALL = tuple(f"recall_{name}" for name in LABEL_NAMES)  # per true class, in code order
METRIC_NAMES = (LOSS, ACCURACY, *RECALL)
CONFUSION = tuple(f"n_{t}_as_{p}" for t in LABEL_NAMES for p in LABEL_NAMES)  # true t predicted p

# --- Rerun: training metrics (metrics/<split>/<name> on the epoch timeline) ----
TIMELINE_EPOCH = "epoch"
ENTITY_METRICS = "metrics"

# --- rollout log (MCAP) and replay (Rerun); DESIGN.md section 6 ---------------
# (appended by the rollout-log / replay work: pantry/rollout/logs/rollout_log.py, pantry/replay/)
# no_move: no legal move exists; loop: the step budget ran out after a state came back
OUTCOME_REASONS = ("solved", "illegal_move", "step_budget", "no_move", "loop")

# MCAP: one file holds every episode; our own messages are JSON with JSON Schemas.
TOPIC_EPISODE = "/pantry/episode"  # one EpisodeHeader per episode, first
TOPIC_STATE = "/pantry/state"  # one per step: poses, expert labels, model probabilities, the move, legality
TOPIC_OUTCOME = "/pantry/outcome"  # one per episode, last
TOPIC_SCENE = "/pantry/scene"  # foxglove.SceneUpdate per step, for Foxglove's 3D panel: objects, move
TOPIC_SCENE_GOALS = "/pantry/scene/goals"  # foxglove.SceneUpdate per episode: table, staging strip, goals
SCHEMA_EPISODE = "pantry.EpisodeHeader"
SCHEMA_STATE = "pantry.State"
SCHEMA_OUTCOME = "pantry.Outcome"
SCHEMA_SCENE = "foxglove.SceneUpdate"
SCENE_FRAME_ID = "world"
LOG_METADATA = "pantry"  # MCAP metadata record holding the run's provenance
LOG_FORMAT_METADATA = "pantry.log"  # MCAP metadata record {"format_version": ...}
# 3: a simulated log's camera images as protobuf foxglove.RawImage (2: base64 in JSON); 2: a
# step's probabilities and move inside its state message (1: own topics)
LOG_FORMAT_VERSION = 3
READABLE_LOG_FORMATS = ("1", "2", "3")  # format 1 is read too: the two topics below, merged into the step
TOPIC_PROBS_V1 = "/pantry/probs"  # format 1 only: a model policy's class probabilities, after its state
TOPIC_MOVE_V1 = "/pantry/move"  # format 1 only: the step's move, after its state (and probabilities)
LOG_CONFIG_ATTACHMENT = CONFIG_YAML

# Rerun: entity paths and timelines of `pantry replay`.
RERUN_APP_ID = "pantry"
TIMELINE_TICK = "tick"  # a step counter over the whole file: scrubs every episode in turn
TIMELINE_EPISODE = "episode"
TIMELINE_STEP = "step"  # the step within its episode
ENTITY_WORLD = "world"
ENTITY_TABLE = "world/table"
ENTITY_STAGING = "world/staging"
ENTITY_OBJECTS = "world/objects"  # world/objects/<i>
ENTITY_GOALS = "world/goals"  # world/goals/<i>
ENTITY_MOVE = "world/move"
ENTITY_LOG = "log"
ENTITY_MOVE_LOG = "log/moves"
ENTITY_EXPERT_MOVE = "world/expert_move"  # where the expert would move, when the model disagrees
ENTITY_PROBS = "probs"  # bar charts of class probabilities at the selected step
ENTITY_PROBS_CHOSEN = "probs/chosen"  # of the object the policy moved
ENTITY_PROBS_EXPERT = "probs/expert"  # of the object the expert would move
ENTITY_ERRORS = "errors"  # errors/<episode>: objects whose predicted class != the expert's label, per step
ENTITY_TRAINING = "training"  # `pantry replay SWEEP`: training/<run>/<split>/<metric> on the epoch timeline

# --- the simulated pipeline (perception=camera executor=arm; pantry.sim) -------
# MCAP topics of a simulated rollout (registered only when the loop runs in the simulator,
# so a plain log keeps its bytes); Foxglove's own schemas where one fits.
TOPIC_SIM_PERCEPTION = "/pantry/sim/perception"  # per step: true and perceived poses, camera pose
TOPIC_CAMERA_CALIBRATION = "/pantry/sim/camera/calibration"  # foxglove.CameraCalibration, per step
TOPIC_CAMERA_TF = (
    "/pantry/sim/camera/tf"  # foxglove.FrameTransform world -> camera (protobuf, the SDK's), per step
)
TOPIC_CAMERA_DEPTH = "/pantry/sim/camera/depth"  # foxglove.RawImage 16UC1, millimetres; 0 = no reading
TOPIC_CAMERA_SEGMENTATION = "/pantry/sim/camera/segmentation"  # foxglove.RawImage mono8, SEG_* codes
TOPIC_CAMERA_RGB = "/pantry/sim/camera/rgb"  # foxglove.RawImage rgb8, the rendered colour image
TOPIC_GRIPPER = "/pantry/sim/gripper"  # foxglove.PoseInFrame, the hand along each move, in time
SCHEMA_SIM_PERCEPTION = "pantry.Perception"
SCHEMA_CAMERA_CALIBRATION = "foxglove.CameraCalibration"
SCHEMA_RAW_IMAGE = "foxglove.RawImage"
SCHEMA_POSE_IN_FRAME = "foxglove.PoseInFrame"
CAMERA_FRAME_ID = "camera"  # OpenCV axes: x right, y down, z forward
SEG_NONE, SEG_TABLE, SEG_ARM = 0, 255, 254  # segmentation codes; object i is i + 1
# Rerun entities of a simulated replay.
ENTITY_CAMERA = "world/camera"  # rr.Transform3D + rr.Pinhole
ENTITY_CAMERA_DEPTH = "world/camera/depth"  # rr.DepthImage
ENTITY_CAMERA_SEGMENTATION = "world/camera/segmentation"  # rr.SegmentationImage
ENTITY_CAMERA_RGB = "world/camera/rgb"  # rr.Image: the rendered colour image
ENTITY_GRIPPER_PATH = "world/gripper/path"  # rr.LineStrips3D: the hand's path of the step's move
ENTITY_GRIPPER = "world/gripper/hand"  # rr.Points3D: where the hand ends the move
ENTITY_PERCEIVED = "world/perceived"  # world/perceived/<i>: wireframe boxes where perception put them
ENTITY_TRUE = "world/true"  # world/true/<i>: wireframe boxes where the simulator has them
SIM_COLLISION = "collision"  # the planned path cuts into another object: refused, nothing moved
SIM_UNREACHABLE = "unreachable"  # IK cannot reach a waypoint gripper-down
SIM_MISSED_GRASP = "missed_grasp"  # the fingers closed on nothing: the box was not where believed
SIM_DROPPED = "dropped"  # the box left the grip on the way (the fingers closed further)
SIM_SLIPPED = "slipped"  # the box settled beyond place_tol of its destination
SIM_UNSTABLE = "unstable"  # the placed box tipped over
SIM_DISTURBED = "disturbed"  # "disturbed k": object k moved during the move
SIM_NOT_FOUND = "not_found"  # an object no view has shown this episode: nothing to plan on
SIM_FAILURES = (
    SIM_COLLISION,
    SIM_UNREACHABLE,
    SIM_MISSED_GRASP,
    SIM_DROPPED,
    SIM_SLIPPED,
    SIM_UNSTABLE,
    SIM_DISTURBED,
    SIM_NOT_FOUND,
)
OUTCOME_MOVE_FAILED = "move_failed"  # an episode's outcome when the arm's move failed (failure column: why)
# the robot believed the scene solved, but the settled simulator has an object off its goal
OUTCOME_OFF_GOAL = "off_goal"
OUTCOME_NOT_FOUND = SIM_NOT_FOUND  # perception never found an object (failure column: not_found)
OUTCOME_TIME_BUDGET = "time_budget"  # the episode's simulated time ran out (sim.time_budget per object)
SIM_OUTCOME_REASONS = (OUTCOME_MOVE_FAILED, OUTCOME_OFF_GOAL, OUTCOME_NOT_FOUND, OUTCOME_TIME_BUDGET)
# episodes.parquet columns and metrics.json keys of a simulated rollout
SIM_FAILURE = "failure"
SIM_POSE_ERROR_MEDIAN = "pose_error_median"
SIM_YAW_ERROR_MEDIAN = "yaw_error_median"  # radians, perception's yaw against the simulator's
SIM_MISSED = "missed_detections"
SIM_DRIFT = "drift"
SIM_PATH_LENGTH = "path_length"
SIM_ARM_DURATION = "arm_duration"
SIM_BELIEF_SOLVED = "belief_solved"  # the robot's own verdict at the end (success is the simulator's)
SIM_AT_GOAL = "objects_at_goal"  # objects the settled simulator has within the goal tolerances
SIM_GOAL_ERROR_MAX = "goal_error_max"  # metres: the largest settled object's distance from its goal pose
SIM_TILT_MAX = "tilt_max"  # radians: the most tilted settled object
SIM_RETRIES = "retries"  # failed moves the episode recovered from (re-perceived, replanned)
SIM_MOVE_FAILURES = "move_failures"  # every failed move's reason, in order ("; " between)
SIM_STEP_COST = ("render_s", "perception_s", "planning_s", "arm_s")  # mean seconds per step
METRICS_SIM = "sim"
