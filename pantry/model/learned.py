"""Message passing that must find the box relations itself: raw geometry and world constants in."""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor, nn

from pantry.keys import N_CLASSES, WORLD_FEATURES
from pantry.model.dense import dense_layout

SCALE = 0.1  # lengths are in units of the clearance, then of 10 of them (0.3 m at 0.03 m)
NODE_CLIP = 1.0  # beyond 10 clearances a goal offset saturates
IN_FEATURES = 9 + len(WORLD_FEATURES)  # pos, goal, size, the world's constants
NODE_FEATURES = 18  # goal - pos (3), heights (2), size (3), edge distances (8), staging, min_gap
PAIR_FEATURES = 24  # per pair of boxes (now, goal) x (now, goal): both corner offsets (6)


@dataclass
class Pairs:
    """The pairs a forward pass passed messages over, and what it computed on them."""

    receiver: Tensor  # (E,) node index of i
    sender: Tensor  # (E,) node index of j
    inputs: Tensor  # (E, 24) the raw corner offsets r_ij the network was given
    hidden: list[Tensor]  # per round, (E, H) the pair layer's activations e_ij
    messages: list[Tensor]  # per round, (E, H) the messages ReLU(M e_ij) that are max-pooled


def unit_of(x: Tensor) -> Tensor:
    """(N, 1) each node's unit of length: its world's gripper clearance (the last column)."""
    unit = x[:, -1:]
    if not bool((unit > 0).all()):
        raise ValueError(
            "model=learned needs a world with gripper_clearance > 0: its lengths are in that unit"
        )
    return unit


def boxes(x: Tensor) -> tuple[Tensor, Tensor]:
    """Lower and upper corners (N, 2, 3) of each object's box now and at its goal, in units."""
    unit = unit_of(x).unsqueeze(1)  # (N, 1, 1)
    centre = torch.stack([x[:, 0:3], x[:, 3:6]], dim=1) / unit  # (N, 2, 3) [node, now/goal]
    size = (x[:, 6:9] / x[:, -1:]).unsqueeze(1)  # (N, 1, 3)
    half = size * size.new_tensor([0.5, 0.5, 0.0])
    return centre - half, centre + size - half


def node_inputs(x: Tensor, edge_clip: float = 10.0) -> Tensor:
    """(N, 18) what each object is on its own, in units of the clearance, bounded.

    Only differences enter: the goal offset, the heights, the size, and the distances of
    the box now and at its goal to the four edges of the work area (x from 0 and from the
    width, y from 0 and from the depth, where the staging strip begins), each saturating at
    `edge_clip` clearances, so that a table larger than any seen in training looks, away
    from its edges, like the tables that were; then the staging strip's depth and the min_gap.
    """
    unit = unit_of(x)
    pos, goal, size = x[:, 0:3] / unit, x[:, 3:6] / unit, x[:, 6:9] / unit
    width, depth, staging, min_gap = (x[:, 9 + k : 10 + k] / unit for k in range(4))
    offset = ((goal - pos) * SCALE).clamp(-NODE_CLIP, NODE_CLIP)
    edges = [
        torch.cat([c[:, 0:1], width - c[:, 0:1], c[:, 1:2], depth - c[:, 1:2]], dim=1) for c in (pos, goal)
    ]
    edges = (torch.cat(edges, dim=1) * SCALE).clamp(-NODE_CLIP, edge_clip * SCALE)
    heights = torch.cat([pos[:, 2:3], goal[:, 2:3]], dim=1) * SCALE
    extra = (torch.cat([staging, min_gap], dim=1) * SCALE).clamp(0.0, NODE_CLIP)
    return torch.cat([offset, heights, size * SCALE, edges, extra], dim=1)


def candidate_pairs(
    lo: Tensor, hi: Tensor, batch: Tensor, n_graphs: int, reach: float
) -> tuple[Tensor, Tensor]:
    """(receiver, sender) node indices of the ordered pairs i != j of one scene whose boxes
    (now or at the goal, any of the four combinations) have footprints closer than `reach`
    (in the unit of :func:`boxes`): the only pairs that pass messages.

    Computed densely per scene (an (n, n) comparison), which is cheap beside the messages.
    """
    n_nodes = lo.shape[0]
    corners = torch.cat([lo.flatten(1), hi.flatten(1)], dim=1)  # (N, 12)
    dense, valid, rank = dense_layout(corners, batch, n_graphs)  # (G, n, 12)
    n = dense.shape[1]
    index = torch.arange(n_nodes, device=lo.device)
    if rank is None:
        node = index.view(n_graphs, n)
    else:
        node = torch.full((n_graphs, n), -1, dtype=torch.int64, device=lo.device)
        node[batch, rank] = index
    d_lo, d_hi = dense[..., :6].view(n_graphs, n, 2, 3), dense[..., 6:].view(n_graphs, n, 2, 3)
    lo_i, hi_i = d_lo[:, :, None, :, None, :2], d_hi[:, :, None, :, None, :2]  # (G, n, 1, 2, 1, 2)
    lo_j, hi_j = d_lo[:, None, :, None, :, :2], d_hi[:, None, :, None, :, :2]  # (G, 1, n, 1, 2, 2)
    over = torch.minimum(hi_i, hi_j) - torch.maximum(lo_i, lo_j)  # (G, n, n, 2, 2, 2)
    gap = -over.amin(dim=-1)  # (G, n, n, 2, 2): the footprints' gap, negative where they overlap
    close = (gap < reach).flatten(-2).any(dim=-1)  # (G, n, n)
    close &= ~torch.eye(n, dtype=torch.bool, device=lo.device)
    if valid is not None:
        close &= valid.unsqueeze(2) & valid.unsqueeze(1)
    g, a, b = close.nonzero(as_tuple=True)
    return node[g, a], node[g, b]


def pair_inputs(
    lo: Tensor, hi: Tensor, receiver: Tensor, sender: Tensor, low: float = -20.0, high: float = 20.0
) -> Tensor:
    """(E, 24) raw corner offsets: for each of i's boxes (now, goal) and each of j's, the
    offsets lo_j - hi_i and lo_i - hi_j per axis (the gap on each side, negative when the
    boxes overlap along it), scaled and saturating at `low` and `high` clearances."""
    lo_i, hi_i = lo[receiver][:, :, None], hi[receiver][:, :, None]  # (E, 2, 1, 3)
    lo_j, hi_j = lo[sender][:, None], hi[sender][:, None]  # (E, 1, 2, 3)
    offsets = torch.cat([lo_j - hi_i, lo_i - hi_j], dim=-1)  # (E, 2, 2, 6)
    return (offsets.flatten(1) * SCALE).clamp(low * SCALE, high * SCALE)


class Learned(nn.Module):
    r"""A relational network that is given the scene's raw geometry and the world's
    constants, and none of the world's predicates: it must find for itself which box
    hems in, rests on, carries or stands in the goal of which.

    Every object arrives as its pose, goal pose and size beside the constants of its
    world (work-area width and depth, staging strip, min_gap, gripper clearance:
    :data:`pantry.keys.WORLD_FEATURES`), as inputs, so one trained network serves any
    world. All lengths are taken in units of the clearance: the expert's labels do not
    change when a whole world is scaled (every rule compares lengths with lengths), so
    neither does the network. Per object (:func:`node_inputs`) it sees the goal offset,
    heights, size and saturating distances to the work area's edges; per ordered pair
    (:func:`pair_inputs`) the 24 corner-to-corner offsets of their boxes now and at the
    goal. Pairs whose footprints stay further apart than ``reach`` clearances send
    nothing (the same cut-off as :class:`Geometric`'s: the labels relate no objects
    further apart), so a node's view of a crowded scene looks like that of a sparse one
    and the cost grows with the neighbours, not with n^2. Then ``layers`` rounds of

    .. math::
        \mathbf{e}_{ij} &= \mathrm{ReLU}(\mathbf{U}\mathbf{h}_i + \mathbf{V}\mathbf{h}_j
            + \mathbf{R}\mathbf{r}_{ij} + \mathbf{b}) \\
        \mathbf{h}_i &\leftarrow \mathrm{LN}\!\left(\mathbf{h}_i + \mathrm{MLP}\!\left(
            [\mathbf{h}_i, \textstyle\max_{j} \mathrm{ReLU}(\mathbf{M}\mathbf{e}_{ij})]\right)\right)

    from :math:`\mathbf{h}_i = \mathrm{ReLU}(\mathbf{W}\mathbf{f}_i)`, and a Linear to the
    class logits. Only the max aggregates: "some neighbour is in my way" holds whatever
    the number of neighbours, where a sum grows with them (a probe with max and sum fell
    from 98 % at 15 objects to 79 % at 50).

    Args:
        in_features (int, optional): 14: pos, goal, size and the five world constants.
            (default: :obj:`14`)
        hidden (int, optional): Width of pair activations and node states. (default: :obj:`64`)
        layers (int, optional): Rounds of message passing. (default: :obj:`4`)
        n_classes (int, optional): Output logits per node. (default: :obj:`3`)
        reach (float, optional): The pairs' cut-off, in clearances. (default: :obj:`2.0`)
        edge_clip (float, optional): Distances to the work area's edges saturate here, in
            clearances. (default: :obj:`10.0`; conf/model/learned.yaml: 2)
        pair_low, pair_high (float, optional): The corner offsets saturate here, in
            clearances. (default: :obj:`-20.0`, :obj:`20.0`; conf/model/learned.yaml: -15, 3)

    Saturation decides how far it extrapolates. On a 0.8 x 0.6 m table every object is
    within 10 clearances of some edge, so with edges saturating at 10 an object in the middle
    of a 2.5 m table (100 objects) shows a combination no training scene had; offsets that
    saturate at +20 clearances do the same for the far boxes of a pair. At 2 clearances for
    the edges and [-15, 3] for the offsets (above the largest sum of two catalog sizes, just
    beyond the reach) the same training (45k states, 8 epochs) scored 97.9 % instead of
    88.7 % on fresh 100-object states.

    Shapes:
        - **input:** node features :math:`(|\mathcal{V}|, 14)`, graph indices
          :math:`(|\mathcal{V}|)`, number of graphs :math:`G`
        - **output:** logits :math:`(|\mathcal{V}|, C)`
    """

    # its pairs are a data-dependent list, which torch.func.vmap cannot batch: seeds train alone
    stackable = False

    def __init__(
        self,
        in_features: int = IN_FEATURES,
        hidden: int = 64,
        layers: int = 4,
        n_classes: int = N_CLASSES,
        reach: float = 2.0,
        edge_clip: float = 10.0,
        pair_low: float = -20.0,
        pair_high: float = 20.0,
    ) -> None:
        super().__init__()
        if in_features != IN_FEATURES:
            raise ValueError(
                f"in_features must be {IN_FEATURES} (pos, goal, size and the world's "
                f"{', '.join(WORLD_FEATURES)}), got {in_features!r}"
            )
        if layers < 1:
            raise ValueError(f"layers must be >= 1, got {layers!r}")
        if not reach > 0:
            raise ValueError(f"reach must be > 0, got {reach!r}")
        if not (edge_clip > 0 and pair_low < 0 < pair_high):
            raise ValueError(
                f"edge_clip must be > 0 and pair_low < 0 < pair_high, got {edge_clip!r}, {pair_low!r}, {pair_high!r}"
            )
        self.in_features, self.hidden, self.reach = in_features, hidden, reach
        self.edge_clip, self.pair_low, self.pair_high = edge_clip, pair_low, pair_high
        self.embed = nn.Linear(NODE_FEATURES, hidden)
        self.lin_receiver = nn.ModuleList(nn.Linear(hidden, hidden) for _ in range(layers))
        self.lin_sender = nn.ModuleList(nn.Linear(hidden, hidden, bias=False) for _ in range(layers))
        self.lin_pair = nn.ModuleList(nn.Linear(PAIR_FEATURES, hidden, bias=False) for _ in range(layers))
        self.lin_message = nn.ModuleList(nn.Linear(hidden, hidden) for _ in range(layers))
        self.update = nn.ModuleList(
            nn.Sequential(nn.Linear(2 * hidden, hidden), nn.ReLU(), nn.Linear(hidden, hidden))
            for _ in range(layers)
        )
        self.norms = nn.ModuleList(nn.LayerNorm(hidden) for _ in range(layers))
        self.head = nn.Linear(hidden, n_classes)

    def forward(self, x: Tensor, batch: Tensor, n_graphs: int) -> Tensor:
        """Logits (N, n_classes) for node features x (N, 14) of n_graphs scenes."""
        return self.run(x, batch, n_graphs)[0]

    def run(self, x: Tensor, batch: Tensor, n_graphs: int, keep: bool = False) -> tuple[Tensor, Pairs | None]:
        """Logits (N, C), and with ``keep`` the pairs and their activations of every round."""
        if x.dim() != 2 or x.shape[1] != self.in_features:
            raise ValueError(f"expected {self.in_features} node features, got x of shape {tuple(x.shape)}")
        lo, hi = boxes(x)
        receiver, sender = candidate_pairs(lo, hi, batch, n_graphs, self.reach)
        pairs = pair_inputs(lo, hi, receiver, sender, self.pair_low, self.pair_high)  # (E, 24)
        h = self.embed(node_inputs(x, self.edge_clip)).relu()  # (N, H)
        index = receiver.unsqueeze(1).expand(-1, self.hidden)  # (E, H)
        kept: list[Tensor] = []
        sent: list[Tensor] = []
        for lin_r, lin_s, lin_p, lin_m, update, norm in zip(
            self.lin_receiver, self.lin_sender, self.lin_pair, self.lin_message, self.update, self.norms,
            strict=True,
        ):  # fmt: skip
            # U h_i + V h_j per node, then gathered: N rows of matmul instead of E
            hidden = (lin_r(h)[receiver] + lin_s(h)[sender] + lin_p(pairs)).relu()  # (E, H)
            if keep:
                kept.append(hidden.detach())
            messages = lin_m(hidden).relu()  # (E, H), >= 0: a node without pairs pools zeros
            if keep:
                sent.append(messages.detach())
            pooled = h.new_zeros(h.shape).scatter_reduce(0, index, messages, "amax", include_self=True)
            h = norm(h + update(torch.cat([h, pooled], dim=1)))  # (N, H)
        out = self.head(h)
        return out, (Pairs(receiver, sender, pairs, kept, sent) if keep else None)

    def extra_repr(self) -> str:
        return (
            f"in_features={self.in_features}, hidden={self.hidden}, reach={self.reach}, "
            f"edge_clip={self.edge_clip}, pair_low={self.pair_low}, pair_high={self.pair_high}"
        )
