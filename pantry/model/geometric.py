"""Message passing over nearby boxes whose edges carry explicit box relations (rests on, hits, hems in)."""

from __future__ import annotations

from collections.abc import Callable

import torch
from torch import Tensor, nn

from pantry.keys import N_CLASSES
from pantry.model.dense import dense_layout, flat_output
from pantry.model.pairs import close_pairs
from pantry.model.relational import parse_aggregations

EPS = 1e-5  # float32 poses: touching faces and equal heights agree to ~1e-7 m; real gaps are >= 1e-3
OVERLAP_SCALE = 0.1  # metres: overlaps and gaps in units of 10 cm, clipped to [-1, 2]
BOXES = ("pos", "goal")  # each object's two boxes: where it stands now, where it must stand
RELATIONS = ("overlap_x", "overlap_y", "overlap_z", "hits", "+x", "-x", "+y", "-y", "rests_on", "carries")
PAIR_FEATURES = len(BOXES) ** 2 * len(RELATIONS)  # 40
NODE_FEATURES = 11  # open, goal - pos (3), pos_z, goal_z, on table now / at goal, sizes (3)


def node_features(pos: Tensor, goal: Tensor, size: Tensor) -> Tensor:
    """(..., n, 11) what each object is on its own (translation invariant): open, goal - pos,
    pos_z, goal_z, on the table now / at goal, sizes."""
    is_open = ((goal - pos).abs() > EPS).any(dim=-1, keepdim=True)
    on_table = torch.cat([pos[..., 2:3], goal[..., 2:3]], dim=-1) <= EPS
    heights = torch.cat([pos[..., 2:3], goal[..., 2:3]], dim=-1)
    return torch.cat([is_open.to(pos.dtype), goal - pos, heights, on_table.to(pos.dtype), size], dim=-1)


def corners(pose: Tensor, size: Tensor) -> tuple[Tensor, Tensor]:
    """Lower and upper corners (..., 3) of boxes whose footprint centre and bottom are `pose`."""
    half = size * size.new_tensor([0.5, 0.5, 0.0])
    return pose - half, pose + size - half


def pair_relations(pos: Tensor, goal: Tensor, size: Tensor, clearance: float) -> tuple[Tensor, Tensor]:
    """What each box of i is to each box of j, and which pairs are near enough to matter.

    For every receiver i, sender j and every pair of boxes (i's now or at goal, j's now or
    at goal), in the order (now, now), (now, goal), (goal, now), (goal, goal):
    the overlap per axis (negative: the gap), whether the boxes share volume, which sides
    of i's box j's box hems in (height ranges and the cross extent overlap, j within
    `clearance` beyond that face), whether i's box rests on j's (bottom at j's top, centre
    of i's footprint on j's top face), and whether j's rests on i's. These are the world's
    own predicates (pantry/world/geometry.py), recomputed here in torch from the model's
    inputs: a model on them is *given* the relations the expert's rules are written in (a
    depth-8 tree over them matches the network, pantry.evaluate.reference).

    Args:
        pos, goal, size: (G, n, 3) each.
        clearance: the world's gripper clearance (metres).

    Returns:
        relations (G, n, n, 40) float, [g, i, j], in the order of the docstring with
        :data:`RELATIONS` inside each box pair; near (G, n, n) bool: some box of i and
        some box of j have footprints closer than twice the clearance (every relation the
        expert's rules use is between such pairs).
    """
    lo_pos, hi_pos = corners(pos, size)
    lo_goal, hi_goal = corners(goal, size)
    lo = torch.stack([lo_pos, lo_goal], dim=2)  # (G, n, 2, 3): [g, object, box]
    hi = torch.stack([hi_pos, hi_goal], dim=2)
    lo_i, hi_i = lo[:, :, None, :, None], hi[:, :, None, :, None]  # (G, n, 1, 2, 1, 3)
    lo_j, hi_j = lo[:, None, :, None], hi[:, None, :, None]  # (G, 1, n, 1, 2, 3)
    relations, over = _box_relations(lo_i, hi_i, lo_j, hi_j, clearance)  # (G, n, n, 2, 2, 10)
    gap = -torch.minimum(over[..., 0], over[..., 1])  # (G, n, n, 2, 2) footprint gap
    close = (gap < 2 * clearance).flatten(-2).any(dim=-1)  # (G, n, n)
    return relations.flatten(-3), close


def _edge_relations(lo_i: Tensor, hi_i: Tensor, lo_j: Tensor, hi_j: Tensor, clearance: float) -> Tensor:
    """:func:`pair_relations`' (E, 40) relations of E pairs of objects given by their boxes'
    corners (E, 2, 3) each (now, goal): the same expressions, for the listed pairs only."""
    relations, _ = _box_relations(lo_i[:, :, None], hi_i[:, :, None], lo_j[:, None], hi_j[:, None], clearance)
    return relations.flatten(-3)  # (E, 40)


def _box_relations(
    lo_i: Tensor, hi_i: Tensor, lo_j: Tensor, hi_j: Tensor, clearance: float
) -> tuple[Tensor, Tensor]:
    """The :data:`RELATIONS` of boxes i against boxes j, given by corners that broadcast
    against each other (last axis x, y, z): relations (..., 10) and the overlap per axis
    (..., 3). One set of expressions for the dense and the listed-pairs forms."""
    over = torch.minimum(hi_i, hi_j) - torch.maximum(lo_i, lo_j)
    shared = over > EPS
    hits = shared.all(dim=-1)
    height = shared[..., 2]
    along_y, along_x = height & shared[..., 1], height & shared[..., 0]

    def near(gap: Tensor) -> Tensor:
        return (gap >= -EPS) & (gap < clearance)

    sides = torch.stack(
        [
            along_y & near(lo_j[..., 0] - hi_i[..., 0]),
            along_y & near(lo_i[..., 0] - hi_j[..., 0]),
            along_x & near(lo_j[..., 1] - hi_i[..., 1]),
            along_x & near(lo_i[..., 1] - hi_j[..., 1]),
        ],
        dim=-1,
    )

    def on_top(lo_a: Tensor, hi_a: Tensor, lo_b: Tensor, hi_b: Tensor) -> Tensor:
        centre = (lo_a[..., :2] + hi_a[..., :2]) / 2
        level = (lo_a[..., 2] - hi_b[..., 2]).abs() <= EPS
        inside = ((centre >= lo_b[..., :2] - EPS) & (centre <= hi_b[..., :2] + EPS)).all(dim=-1)
        return level & inside

    rests_on = on_top(lo_i, hi_i, lo_j, hi_j)
    carries = on_top(lo_j, hi_j, lo_i, hi_i)
    scaled = (over / OVERLAP_SCALE).clamp(-1.0, 2.0)
    flags = torch.cat([hits.unsqueeze(-1), sides, rests_on.unsqueeze(-1), carries.unsqueeze(-1)], dim=-1)
    return torch.cat([scaled, flags.to(scaled.dtype)], dim=-1), over


class Geometric(nn.Module):
    r"""A relational network on a radius graph of boxes, its edges typed by the box relations
    the expert's rules are written in.

    :class:`Relational` sees pairs only as differences of poses and must discover "j's goal
    box hits i's box" or "i rests on j" from them; its errors (scripts/error_rules.py) sit
    exactly there: an object on a carrier that must move, an object standing in another's
    goal. Here each ordered pair :math:`(i, j)` carries :math:`\mathbf{r}_{ij}`, the world's
    predicates for the four combinations of the two objects' boxes now and at their goals
    (:func:`pair_relations`: overlaps, intersection, the sides j hems in, rests on, carries),
    and messages flow only between objects whose boxes come within twice the gripper
    clearance (none of the expert's rules relates objects further apart), so that what a
    node receives looks the same in a crowded 100-object scene as in a 5-object one. The
    expert's rules chain (an object must move when its carrier must, a goal is reachable when
    its future carrier stays), hence several rounds with residual updates:

    .. math::
        \mathbf{h}^{(0)}_i &= \mathrm{ReLU}(\mathbf{W}_0 \mathbf{f}_i)\qquad
            \mathbf{f}_i = [\mathrm{open}_i, \mathbf{g}_i - \mathbf{p}_i, p^z_i, g^z_i,
            [p^z_i = 0], [g^z_i = 0], \mathbf{s}_i] \\
        \mathbf{m}_{ij} &= \mathrm{ReLU}\!\left(\mathbf{\Theta}_2 \mathrm{ReLU}\!\left(
            \mathbf{\Theta}_1 [\mathbf{h}_i, \mathbf{h}_j, \mathbf{r}_{ij}]\right)\right) \\
        \mathbf{h}_i &\leftarrow \mathrm{LN}\!\left(\mathbf{h}_i + \mathrm{MLP}\!\left(
            [\mathbf{h}_i, \textstyle\max_{j \in \mathcal{N}(i)} \mathbf{m}_{ij}]\right)\right)

    (the max can be joined by a sum or a mean, ``aggr="max+add"``), and a Linear from the
    last :math:`\mathbf{h}` to the class logits. Only heights and
    differences of poses enter, so the output is invariant to sliding a scene in
    :math:`x, y`, and equivariant to permuting the objects. The inputs are the same as every
    other model's (poses, goals, sizes); the clearance is a constant of the world it is
    built for.

    Args:
        in_features (int, optional): 9 (pos, goal, size): the relations need the boxes.
            (default: :obj:`9`)
        hidden (int, optional): Width of messages and node states. (default: :obj:`64`)
        layers (int, optional): Rounds of message passing. (default: :obj:`4`)
        n_classes (int, optional): Output logits per node. (default: :obj:`3`)
        aggr (str, optional): Aggregations over the neighbours (``max``, ``add``,
            ``mean``), several joined by ``+`` concatenated. (default: :obj:`"max"`)
        clearance (float, optional): The world's gripper clearance in metres.
            (default: :obj:`0.03`)

    Shapes:
        - **input:** node features :math:`(|\mathcal{V}|, 9)`, graph indices
          :math:`(|\mathcal{V}|)`, number of graphs :math:`G`
        - **output:** logits :math:`(|\mathcal{V}|, C)`
    """

    def __init__(
        self,
        in_features: int = 9,
        hidden: int = 64,
        layers: int = 4,  # must-move spreads up a 3-level stack, then reaches who waits on it
        n_classes: int = N_CLASSES,
        aggr: str = "max",  # "some neighbour hits my goal"; max+add scored 97.9 % at n = 100, max 99.5 %
        clearance: float = 0.03,  # conf/world/table*.yaml's gripper_clearance
    ) -> None:
        super().__init__()
        if in_features != 9:
            raise ValueError(
                f"in_features must be 9 (pos, goal, size: model.include_sizes=true), got {in_features!r}"
            )
        if layers < 1:
            raise ValueError(f"layers must be >= 1, got {layers!r}")
        if not clearance > 0:
            raise ValueError(f"clearance must be > 0, got {clearance!r}")
        self.aggregations = parse_aggregations(aggr)
        self.in_features, self.hidden, self.aggr, self.clearance = in_features, hidden, aggr, clearance
        self.embed = nn.Linear(NODE_FEATURES, hidden)
        self.lin_receiver = nn.ModuleList(nn.Linear(hidden, hidden) for _ in range(layers))
        self.lin_sender = nn.ModuleList(nn.Linear(hidden, hidden, bias=False) for _ in range(layers))
        self.lin_pair = nn.ModuleList(nn.Linear(PAIR_FEATURES, hidden, bias=False) for _ in range(layers))
        self.lin_message = nn.ModuleList(nn.Linear(hidden, hidden) for _ in range(layers))
        width = hidden * (1 + len(self.aggregations))
        self.update = nn.ModuleList(
            nn.Sequential(nn.Linear(width, hidden), nn.ReLU(), nn.Linear(hidden, hidden))
            for _ in range(layers)
        )
        self.norms = nn.ModuleList(nn.LayerNorm(hidden) for _ in range(layers))
        self.head = nn.Linear(hidden, n_classes)
        self.reset_parameters()

    def reset_parameters(self) -> None:
        """Re-draw every weight (``nn.Linear``'s Kaiming-uniform init; LayerNorm to identity)."""
        for module in self.modules():
            if isinstance(module, (nn.Linear, nn.LayerNorm)):
                module.reset_parameters()

    def forward(self, x: Tensor, batch: Tensor, n_graphs: int) -> Tensor:
        """Logits (N, n_classes) for node features x (N, 9) of n_graphs scenes."""
        if x.shape[1] != self.in_features:
            raise ValueError(f"expected {self.in_features} node features, got x of shape {tuple(x.shape)}")
        dense, valid, rank = dense_layout(x, batch, n_graphs)  # (G, n, 9)
        return flat_output(self.forward_pairs(dense, valid), batch, rank)  # (N, C)

    def all_pairs_forward(self, x: Tensor, batch: Tensor, n_graphs: int) -> Tensor:
        """`forward` computed over every pair, the far ones masked away (`forward_dense`): the
        plain form of the model, which tests hold `forward` to."""
        dense, valid, rank = dense_layout(x, batch, n_graphs)  # (G, n, 9)
        n = dense.shape[1]
        pairs = ~torch.eye(n, dtype=torch.bool, device=x.device)  # (n, n)
        if valid is not None:  # mixed sizes: padding neither sends nor receives
            pairs = valid.unsqueeze(2) & valid.unsqueeze(1) & pairs  # (G, n, n)
        return flat_output(self.forward_dense(dense, pairs), batch, rank)  # (N, C)

    def forward_pairs(self, x: Tensor, valid: Tensor | None = None) -> Tensor:
        """Logits (G, n, C) for scenes laid out as (G, n, 9), messages over the close pairs only.

        `forward_dense` computes every pair's relations and messages and masks all but the
        close ones away; here only the close pairs (a few per object: about 7 % of them at
        100 objects) are listed (`pairs.close_pairs`, the same test on the same numbers),
        their relations computed by the same expressions, and their messages pooled per
        receiver: max into zeros (messages are >= 0, so that is the masked max), sums by
        `index_add`, means over the close pairs' count. The pair-wise Linears run on (E, F)
        rows instead of (G, n, n, F) ones, which may round the last bit differently: the
        logits equal `forward_dense`'s to float precision (tests compare them).
        """
        g_count, n = x.shape[:2]
        pos, goal, size = x[..., 0:3], x[..., 3:6], x[..., 6:9]  # (G, n, 3) each
        lo_pos, hi_pos = corners(pos, size)
        lo_goal, hi_goal = corners(goal, size)
        lo = torch.stack([lo_pos, lo_goal], dim=2)  # (G, n, 2, 3): [g, object, box]
        hi = torch.stack([hi_pos, hi_goal], dim=2)
        g, i, j = close_pairs(lo, hi, 2 * self.clearance, valid)  # (E,) each: graph, receiver, sender
        relations = _edge_relations(lo[g, i], hi[g, i], lo[g, j], hi[g, j], self.clearance)  # (E, 40)
        receivers, senders = g * n + i, g * n + j  # (E,) rows of the flat (G n, H) node states
        degree = None
        if "mean" in self.aggregations:
            degree = torch.bincount(receivers, minlength=g_count * n).clamp(min=1).to(x.dtype)[:, None]
        h = self.embed(self.node_features(pos, goal, size)).relu()  # (G, n, H)
        for receiver, sender, pair, message, update, norm in self._rounds():
            flat = h.reshape(g_count * n, -1)
            r, s = receiver(flat), sender(flat)  # (G n, H)
            # index_select, not r[receivers]: its backward is one index_add, not a sort
            hidden_ij = (r.index_select(0, receivers) + s.index_select(0, senders) + pair(relations)).relu()
            messages = message(hidden_ij).relu()  # (E, H), >= 0
            pooled = []
            for a in self.aggregations:
                if a == "max":
                    index = receivers[:, None].expand_as(messages)
                    pooled.append(torch.zeros_like(flat).scatter_reduce(0, index, messages, "amax"))
                else:
                    total = torch.zeros_like(flat).index_add(0, receivers, messages)
                    pooled.append(total / degree if a == "mean" else total)
            pooled = [p.reshape(g_count, n, -1) for p in pooled]
            h = norm(h + update(torch.cat([h, *pooled], dim=-1)))  # (G, n, H)
        return self.head(h)  # (G, n, C)

    def _rounds(self):
        """Each round's layers, in order: receiver, sender, pair, message, update, norm."""
        return zip(
            self.lin_receiver,
            self.lin_sender,
            self.lin_pair,
            self.lin_message,
            self.update,
            self.norms,
            strict=True,
        )

    def node_features(self, pos: Tensor, goal: Tensor, size: Tensor) -> Tensor:
        """(G, n, 11) what each object is on its own: :func:`node_features`."""
        return node_features(pos, goal, size)

    def forward_dense(self, x: Tensor, pairs: Tensor) -> Tensor:
        """Logits (G, n, C) for scenes laid out as (G, n, 9); ``pairs[g, i, j]``: j may send to i."""
        pos, goal, size = x[..., 0:3], x[..., 3:6], x[..., 6:9]  # (G, n, 3) each
        relations, close = pair_relations(pos, goal, size, self.clearance)  # (G, n, n, 40), (G, n, n)
        mask = (close & pairs).unsqueeze(-1)  # (G, n, n, 1)
        h = self.embed(self.node_features(pos, goal, size)).relu()  # (G, n, H)
        for receiver, sender, pair, message, update, norm in self._rounds():
            hidden_ij = (
                receiver(h).unsqueeze(2) + sender(h).unsqueeze(1) + pair(relations)
            ).relu()  # (G, n, n, H)
            messages = message(hidden_ij).relu().masked_fill(~mask, 0.0)  # (G, n, n, H), >= 0
            pooled = [messages.amax(dim=2) if a == "max" else messages.sum(dim=2) for a in self.aggregations]
            if "mean" in self.aggregations:
                degree = mask.sum(dim=2).clamp(min=1)  # (G, n, 1)
                pooled = [p / degree if a == "mean" else p for p, a in zip(pooled, self.aggregations)]
            h = norm(h + update(torch.cat([h, *pooled], dim=-1)))  # (G, n, H)
        return self.head(h)  # (G, n, C)

    def frozen(self, n: int) -> Callable[[Tensor], Tensor]:
        """Logits (G n, n_classes) of G scenes of n objects, x (G n, 9) scene after scene, with
        the weights as they are now: the planning loop's form of `forward` (no graph index,
        no layout: the scenes are whole and of one size)."""

        def logits(x: Tensor) -> Tensor:
            dense = x.reshape(-1, n, x.shape[1])  # (G, n, 9)
            return self.forward_pairs(dense).reshape(dense.shape[0] * n, -1)  # (G n, C)

        return logits

    def extra_repr(self) -> str:
        return f"in_features={self.in_features}, hidden={self.hidden}, aggr={self.aggr!r}, clearance={self.clearance}"
