"""A relational message-passing network whose messages see pairwise relative geometry."""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from pantry.keys import N_CLASSES
from pantry.model.graph_conv import equal_graph_size

AGGREGATIONS = ("max", "mean", "add")


class Relational(nn.Module):
    r"""An interaction network (`Battaglia et al., 2016 <https://arxiv.org/abs/1612.00222>`_)
    in the EdgeConv form (`Wang et al., 2019 <https://arxiv.org/abs/1801.07829>`_) for scenes
    seen as complete graphs: per-object action logits from what each pair of boxes is to
    each other.

    The paper's labels (DESIGN.md section 3) are relations between boxes (rests on,
    goal box intersects, neighbour within the gripper clearance), and such relations do
    not change when a scene slides across the table. So the network never sees an
    absolute :math:`x` or :math:`y`: node :math:`i` starts from what is translation
    invariant about it alone,

    .. math::
        \mathbf{h}^{(0)}_i = \left[\mathbf{g}_i - \mathbf{p}_i,\; p^z_i,\; g^z_i\;
        (,\; \mathbf{s}_i)\right]

    (offset to its goal, which says whether it is still to move; the heights, which
    say whether it stands on the table or on something), and every round
    :math:`\ell` passes messages built from the pair's relative poses:

    .. math::
        \mathbf{r}_{ij} &= \left[\mathbf{p}_j - \mathbf{p}_i,\; \mathbf{g}_j - \mathbf{p}_i,\;
            \mathbf{p}_j - \mathbf{g}_i,\; \mathbf{g}_j - \mathbf{g}_i\;
            (,\; \mathbf{s}_i,\; \mathbf{s}_j)\right]

        \mathbf{m}_i &= \bigoplus_{j \neq i} \mathrm{ReLU}\!\left(\mathbf{\Theta}_2\,
            \mathrm{ReLU}\!\left(\mathbf{\Theta}_1
            [\mathbf{h}_i, \mathbf{h}_j, \mathbf{r}_{ij}] + \mathbf{b}_1\right) + \mathbf{b}_2\right)

        \mathbf{h}^{(\ell+1)}_i &= \mathrm{ReLU}\!\left(\mathbf{\Theta}_4\,
            \mathrm{ReLU}\!\left(\mathbf{\Theta}_3 [\mathbf{h}_i, \mathbf{m}_i]
            + \mathbf{b}_3\right) + \mathbf{b}_4\right)

    with :math:`\mathbf{p}, \mathbf{g}, \mathbf{s}` position, goal and size (the sizes
    only with ``include_sizes``), and :math:`\bigoplus` a max, mean or sum over the
    other objects; a node without any gets a zero message. Messages pass a final ReLU
    so that zero is the identity of the max: an object alone on the table then gets
    the message of one whose neighbours show nothing, instead of an input it never
    saw (without it, trained on 5-object scenes, the max network labelled every
    1-object scene wrongly). A Linear maps the last :math:`\mathbf{h}` to the class
    logits. The output is equivariant to permuting the objects and invariant to
    shifting a whole scene in :math:`x, y`.

    :math:`\mathbf{\Theta}_1` acts on a concatenation, so it splits into a receiver
    part and a sender part that are computed once per node; only the ReLU,
    :math:`\mathbf{\Theta}_2` and the aggregation run per pair, on dense
    :math:`(G, n, n, H)` tensors.

    Args:
        in_features (int, optional): Node features of the input: 6 for the paper's
            (pos, goal), 9 with the sizes appended. (default: :obj:`6`)
        hidden (int, optional): Width :math:`H` of messages and node states.
            (default: :obj:`64`)
        layers (int, optional): Rounds of message passing. (default: :obj:`2`)
        n_classes (int, optional): Output logits per node. (default: :obj:`3`)
        aggr (str, optional): The aggregation over neighbours
            (:obj:`"max"`, :obj:`"mean"`, :obj:`"add"`). (default: :obj:`"max"`)

    Shapes:
        - **input:**
          node features :math:`(|\mathcal{V}|, F_{in})`,
          graph indices :math:`(|\mathcal{V}|)` (nodes in any order; contiguous
          equal-size graphs take the fast path),
          number of graphs :math:`G`
        - **output:** logits :math:`(|\mathcal{V}|, C)`
    """

    def __init__(
        self,
        in_features: int = 6,  # pos and goal (x, y, z); 9 with the box sizes appended
        hidden: int = 64,  # most of the accuracy of 128 at half the time (conf/model/relational.yaml)
        layers: int = 2,  # two hops: blocked-by chains and "would surround" need a neighbour's view
        n_classes: int = N_CLASSES,  # target, leave, intermediate
        aggr: str = "max",  # "is there some j that ..." is a max; it also stays flat in n
    ) -> None:
        super().__init__()
        if in_features not in (6, 9):
            raise ValueError(f"in_features must be 6 (pos, goal) or 9 (pos, goal, size), got {in_features!r}")
        if layers < 1:
            raise ValueError(f"layers must be >= 1, got {layers!r}")
        if aggr not in AGGREGATIONS:
            raise ValueError(f"aggr must be one of {AGGREGATIONS}, got {aggr!r}")
        self.in_features = in_features
        self.hidden = hidden
        self.aggr = aggr
        self.include_sizes = in_features == 9
        n_sizes = 3 if self.include_sizes else 0
        self.node_features = 5 + n_sizes  # goal - pos (3), pos_z, goal_z, sizes
        self.pair_features = 12 + 2 * n_sizes  # four relative poses (3 each), both sizes
        widths = [self.node_features] + [hidden] * layers
        # Θ1 over [h_i, h_j, r_ij], Θ2 on the pair's hidden layer, Θ3 and Θ4 for the update.
        self.lin_edge = nn.ModuleList(nn.Linear(2 * w + self.pair_features, hidden) for w in widths[:-1])
        self.lin_message = nn.ModuleList(nn.Linear(hidden, hidden) for _ in widths[:-1])
        self.lin_update = nn.ModuleList(nn.Linear(w + hidden, hidden) for w in widths[:-1])
        self.lin_node = nn.ModuleList(nn.Linear(hidden, hidden) for _ in widths[:-1])
        self.head = nn.Linear(hidden, n_classes)
        self.reset_parameters()

    def reset_parameters(self) -> None:
        """Re-draw every weight (``nn.Linear``'s Kaiming-uniform init)."""
        for module in self.modules():
            if isinstance(module, nn.Linear):
                module.reset_parameters()

    def forward(self, x: Tensor, batch: Tensor, n_graphs: int) -> Tensor:
        """Logits (N, n_classes) for node features x (N, F) of n_graphs complete graphs."""
        if x.shape[1] != self.in_features:
            raise ValueError(f"expected {self.in_features} node features, got x of shape {tuple(x.shape)}")
        n = equal_graph_size(batch, n_graphs)
        if n is not None:  # every batch of a single-count dataset: a view, no copy
            dense = x.reshape(n_graphs, n, self.in_features)  # (G, n, F)
            # Only the diagonal is masked; one (1, n, n) mask serves every graph.
            pairs = ~torch.eye(n, dtype=torch.bool, device=x.device).unsqueeze(0)  # (1, n, n)
            return self.forward_dense(dense, pairs).reshape(x.shape[0], -1)  # (N, C)
        # Mixed sizes: pad every graph to the largest, and mask the padding out of the pairs.
        sizes = torch.bincount(batch, minlength=n_graphs)  # (G,)
        n_max = int(sizes.max())
        order = torch.argsort(batch, stable=True)  # (N,) nodes grouped by graph, in input order
        starts = torch.cumsum(sizes, 0) - sizes  # (G,)
        rank = torch.empty_like(batch)  # (N,) position of each node in its graph
        rank[order] = torch.arange(x.shape[0], device=x.device) - starts[batch[order]]
        dense = x.new_zeros(n_graphs, n_max, self.in_features)  # (G, n_max, F)
        dense[batch, rank] = x
        valid = torch.arange(n_max, device=x.device) < sizes.unsqueeze(1)  # (G, n_max)
        eye = torch.eye(n_max, dtype=torch.bool, device=x.device)  # (n_max, n_max)
        pairs = valid.unsqueeze(2) & valid.unsqueeze(1) & ~eye  # (G, n_max, n_max)
        return self.forward_dense(dense, pairs)[batch, rank]  # (N, C)

    def forward_dense(self, x: Tensor, pairs: Tensor) -> Tensor:
        """Logits (G, n, C) for graphs laid out as (G, n, F); ``pairs[g, i, j]``: j sends to i."""
        pos, goal = x[..., 0:3], x[..., 3:6]  # (G, n, 3) each
        sizes = x[..., 6:9] if self.include_sizes else x[..., 6:6]  # (G, n, 3) or (G, n, 0)
        h = torch.cat([goal - pos, pos[..., 2:3], goal[..., 2:3], sizes], dim=-1)  # (G, n, 5 + S)
        geometry = torch.cat([pos, goal, sizes], dim=-1)  # (G, n, 6 + S), only differences reach Θ1
        mask = pairs.unsqueeze(-1)  # (G or 1, n, n, 1)
        degree = pairs.sum(dim=2, keepdim=True).clamp_(min=1)  # (G or 1, n, 1), for the mean
        for edge, message, update, node in zip(
            self.lin_edge, self.lin_message, self.lin_update, self.lin_node, strict=True
        ):
            receiver, sender = self._split_edge_weight(edge.weight, h.shape[-1])
            node_terms = torch.cat([h, geometry], dim=-1)  # (G, n, width + 6 + S)
            u = F.linear(node_terms, receiver, edge.bias)  # (G, n, H)
            v = F.linear(node_terms, sender)  # (G, n, H)
            # Θ1 [h_i, h_j, r_ij] + b1 = u_i + v_j: the pair layer is a broadcast sum.
            hidden_ij = (u.unsqueeze(2) + v.unsqueeze(1)).relu_()  # (G, n, n, H), [g, i, j]
            messages = message(hidden_ij).relu_().masked_fill(~mask, 0.0)  # (G, n, n, H), >= 0
            # Messages are >= 0, so the zeros outside `pairs` never win a max: the max over
            # neighbours, or 0 for a node that has none; the sum and mean ignore them too.
            if self.aggr == "max":
                m = messages.amax(dim=2)  # (G, n, H)
            else:
                m = messages.sum(dim=2)  # (G, n, H)
                m = m / degree if self.aggr == "mean" else m
            h = node(update(torch.cat([h, m], dim=-1)).relu_()).relu_()  # (G, n, H)
        return self.head(h)  # (G, n, C)

    def _split_edge_weight(self, weight: Tensor, width: int) -> tuple[Tensor, Tensor]:
        """Θ1's columns regrouped into the weights of the receiver's and the sender's node terms.

        Θ1 [h_i, h_j, p_j - p_i, g_j - p_i, p_j - g_i, g_j - g_i, s_i, s_j] is
        (W_i h_i - (A + B) p_i - (C + D) g_i + S_i s_i) + (W_j h_j + (A + C) p_j + (B + D) g_j + S_j s_j)
        with Θ1 = [W_i | W_j | A | B | C | D | S_i | S_j]; the receiver's and the sender's
        position weights sum to zero, which is the translation invariance.
        """
        n_sizes = 3 if self.include_sizes else 0
        w_i, w_j = weight[:, :width], weight[:, width : 2 * width]  # (H, width) each
        a, b, c, d = weight[:, 2 * width : 2 * width + 12].split(3, dim=1)  # (H, 3) each
        s_i = weight[:, 2 * width + 12 : 2 * width + 12 + n_sizes]  # (H, S)
        s_j = weight[:, 2 * width + 12 + n_sizes :]  # (H, S)
        receiver = torch.cat([w_i, -(a + b), -(c + d), s_i], dim=1)  # (H, width + 6 + S)
        sender = torch.cat([w_j, a + c, b + d, s_j], dim=1)  # (H, width + 6 + S)
        return receiver, sender

    def extra_repr(self) -> str:
        return f"in_features={self.in_features}, hidden={self.hidden}, aggr={self.aggr!r}"
