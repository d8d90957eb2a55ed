"""Every row of a generated dataset is a state of the reference expert's episode.

The labels, the recorded move and the step counter are checked against the
independent reference of tests/reference, state by state.
"""

from __future__ import annotations

import numpy as np

from pantry import keys
from pantry.dataset import read_tables, write_dataset
from tests import reference as ref
from tests.conftest import generate_config


def test_rows_are_the_reference_experts_states(tmp_path) -> None:
    n = 5
    write_dataset(tmp_path / "d", generate_config("n_graphs=60", "seed=4", f"n_objects={n}"))
    nodes, graphs, _ = read_tables(tmp_path / "d")

    def per_node(columns) -> np.ndarray:
        return np.stack([nodes.column(c).to_numpy() for c in columns], axis=1).reshape(-1, n, 3)

    pos, goal, sizes = per_node(keys.POS), per_node(keys.GOAL), per_node(keys.SIZE)
    labels = nodes.column(keys.LABEL).to_numpy().reshape(-1, n)
    node_steps = nodes.column(keys.STEP).to_numpy().reshape(-1, n)
    episode = graphs.column(keys.EPISODE_ID).to_numpy()
    step = graphs.column(keys.STEP).to_numpy()
    action = graphs.column(keys.ACTION_NODE).to_numpy(), graphs.column(keys.ACTION_KIND).to_numpy()
    dest = np.stack([graphs.column(c).to_numpy() for c in keys.DEST], axis=1)
    assert len(step) == 60
    for g in range(len(step)):
        state = ref.RefState.of(sizes[g], pos[g], goal[g])
        want = ref.analyse(state).labels
        assert labels[g].tolist() == want, f"graph {g}"
        node, kind = ref.choose(state, want)
        assert (int(action[0][g]), int(action[1][g])) == (node, kind), f"graph {g}"
        if kind == ref.TARGET:
            np.testing.assert_array_equal(dest[g], goal[g][node])
        # step counts the moves made so far in this episode
        first = g == 0 or episode[g] != episode[g - 1]
        assert step[g] == (0 if first else step[g - 1] + 1)
        assert node_steps[g].tolist() == [step[g]] * n
        if first and g > 0:
            assert episode[g] == episode[g - 1] + 1
