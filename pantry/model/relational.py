"""A relational message-passing network whose messages see pairwise relative geometry."""

from __future__ import annotations

from collections.abc import Callable

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from pantry.keys import N_CLASSES
from pantry.model.dense import dense_layout, flat_output

AGGREGATIONS = ("max", "mean", "add")


def parse_aggregations(aggr: str) -> tuple[str, ...]:
    """``"max+mean"`` -> ("max", "mean"): the aggregations whose results are concatenated."""
    parts = tuple(aggr.split("+"))
    if not parts or any(p not in AGGREGATIONS for p in parts) or len(set(parts)) != len(parts):
        raise ValueError(f"aggr must be one of {AGGREGATIONS} or several joined by '+', got {aggr!r}")
    return parts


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
            (:obj:`"max"`, :obj:`"mean"`, :obj:`"add"`), or several joined by ``+``
            (e.g. :obj:`"max+mean"`), whose results are concatenated into
            :math:`\mathbf{m}_i`: the max says whether some neighbour shows a relation,
            the mean or sum how many do. (default: :obj:`"max"`)
        residual (bool, optional): From the second round on, add the update to the node
            state, :math:`\mathbf{h}^{(\ell+1)} = \mathbf{h}^{(\ell)} + \ldots`, so that
            deeper networks start near the shallower one. (default: :obj:`False`)
        norm (bool, optional): A LayerNorm over each node state after every round
            (per node, so the equivariance and the invariance stay). (default: :obj:`False`)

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
        residual: bool = False,
        norm: bool = False,
    ) -> None:
        super().__init__()
        if in_features not in (6, 9):
            raise ValueError(f"in_features must be 6 (pos, goal) or 9 (pos, goal, size), got {in_features!r}")
        if layers < 1:
            raise ValueError(f"layers must be >= 1, got {layers!r}")
        self.aggregations = parse_aggregations(aggr)
        self.in_features = in_features
        self.hidden = hidden
        self.aggr = aggr
        self.residual = residual
        self.include_sizes = in_features == 9
        n_sizes = 3 if self.include_sizes else 0
        self.node_features = 5 + n_sizes  # goal - pos (3), pos_z, goal_z, sizes
        self.pair_features = 12 + 2 * n_sizes  # four relative poses (3 each), both sizes
        widths = [self.node_features] + [hidden] * layers
        # Θ1 over [h_i, h_j, r_ij], Θ2 on the pair's hidden layer, Θ3 and Θ4 for the update.
        self.lin_edge = nn.ModuleList(nn.Linear(2 * w + self.pair_features, hidden) for w in widths[:-1])
        self.lin_message = nn.ModuleList(nn.Linear(hidden, hidden) for _ in widths[:-1])
        width_m = hidden * len(self.aggregations)
        self.lin_update = nn.ModuleList(nn.Linear(w + width_m, hidden) for w in widths[:-1])
        self.lin_node = nn.ModuleList(nn.Linear(hidden, hidden) for _ in widths[:-1])
        self.norms = nn.ModuleList(nn.LayerNorm(hidden) if norm else nn.Identity() for _ in widths[:-1])
        self.head = nn.Linear(hidden, n_classes)
        self.reset_parameters()

    def reset_parameters(self) -> None:
        """Re-draw every weight (``nn.Linear``'s Kaiming-uniform init; LayerNorm to identity)."""
        for module in self.modules():
            if isinstance(module, (nn.Linear, nn.LayerNorm)):
                module.reset_parameters()

    def forward(self, x: Tensor, batch: Tensor, n_graphs: int) -> Tensor:
        """Logits (N, n_classes) for node features x (N, F) of n_graphs complete graphs."""
        if x.shape[1] != self.in_features:
            raise ValueError(f"expected {self.in_features} node features, got x of shape {tuple(x.shape)}")
        dense, valid, rank = dense_layout(x, batch, n_graphs)  # (G, n, F)
        n = dense.shape[1]
        eye = torch.eye(n, dtype=torch.bool, device=x.device)  # (n, n)
        if valid is None:  # one size: only the diagonal is masked, one (1, n, n) mask for all
            pairs = ~eye.unsqueeze(0)  # (1, n, n)
        else:  # mixed sizes: the padding is masked out of the pairs too
            pairs = valid.unsqueeze(2) & valid.unsqueeze(1) & ~eye  # (G, n, n)
        return flat_output(self.forward_dense(dense, pairs), batch, rank)  # (N, C)

    def forward_dense(self, x: Tensor, pairs: Tensor) -> Tensor:
        """Logits (G, n, C) for graphs laid out as (G, n, F); ``pairs[g, i, j]``: j sends to i."""
        pos, goal = x[..., 0:3], x[..., 3:6]  # (G, n, 3) each
        sizes = x[..., 6:9] if self.include_sizes else x[..., 6:6]  # (G, n, 3) or (G, n, 0)
        h = torch.cat([goal - pos, pos[..., 2:3], goal[..., 2:3], sizes], dim=-1)  # (G, n, 5 + S)
        geometry = torch.cat([pos, goal, sizes], dim=-1)  # (G, n, 6 + S), only differences reach Θ1
        mask = pairs.unsqueeze(-1)  # (G or 1, n, n, 1)
        degree = pairs.sum(dim=2, keepdim=True).clamp_(min=1)  # (G or 1, n, 1), for the mean
        for edge, message, update, node, norm in zip(
            self.lin_edge, self.lin_message, self.lin_update, self.lin_node, self.norms, strict=True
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
            m = torch.cat([self._aggregate(messages, degree, a) for a in self.aggregations], dim=-1)
            new = node(update(torch.cat([h, m], dim=-1)).relu_()).relu_()  # (G, n, H)
            h = norm(h + new if self.residual and h.shape[-1] == new.shape[-1] else new)
        return self.head(h)  # (G, n, C)

    def frozen(self, n: int) -> Callable[[Tensor], Tensor]:
        """Logits (G n, n_classes) of G complete graphs of n objects, x (G n, F) graph after
        graph, with the weights as they are now.

        The planning loop's form of `forward` (weights do not change during a rollout; a
        lookahead scores several successor states in one call): Θ1's receiver and sender
        weights are regrouped once here instead of in every call, and the pairs j = i are
        zeroed in place on the diagonal instead of through an (n, n) mask over every pair,
        which at 100 objects was a fifth of the time. The same operations on the same
        values as `forward` otherwise, so the same logits bit for bit (tests compare them).
        """
        layers = []
        width = self.node_features
        for edge, message, update, node, norm in zip(
            self.lin_edge, self.lin_message, self.lin_update, self.lin_node, self.norms, strict=True
        ):
            receiver, sender = self._split_edge_weight(edge.weight, width)
            layers.append((receiver, sender, edge.bias, message, update, node, norm))
            width = self.hidden
        eye = torch.eye(n, dtype=torch.bool)
        degree = (~eye).unsqueeze(0).sum(dim=2, keepdim=True).clamp_(min=1)  # (1, n, 1): n - 1
        n_sizes = 3 if self.include_sizes else 0

        def logits(x: Tensor) -> Tensor:
            dense = x.reshape(-1, n, x.shape[1])  # (G, n, F)
            pos, goal, sizes = dense[..., 0:3], dense[..., 3:6], dense[..., 6 : 6 + n_sizes]
            h = torch.cat([goal - pos, pos[..., 2:3], goal[..., 2:3], sizes], dim=-1)  # (G, n, 5 + S)
            geometry = torch.cat([pos, goal, sizes], dim=-1)  # (G, n, 6 + S)
            for receiver, sender, bias, message, update, node, norm in layers:
                node_terms = torch.cat([h, geometry], dim=-1)
                u = F.linear(node_terms, receiver, bias)  # (G, n, H)
                v = F.linear(node_terms, sender)  # (G, n, H)
                hidden_ij = (u.unsqueeze(2) + v.unsqueeze(1)).relu_()  # (G, n, n, H)
                messages = message(hidden_ij).relu_()  # (G, n, n, H), >= 0
                messages.diagonal(dim1=1, dim2=2).zero_()  # no message from an object to itself
                m = torch.cat([self._aggregate(messages, degree, a) for a in self.aggregations], dim=-1)
                new = node(update(torch.cat([h, m], dim=-1)).relu_()).relu_()  # (G, n, H)
                h = norm(h + new if self.residual and h.shape[-1] == new.shape[-1] else new)
            return self.head(h).reshape(-1, self.head.out_features)  # (G n, C)

        return logits

    @staticmethod
    def _aggregate(messages: Tensor, degree: Tensor, aggr: str) -> Tensor:
        """(G, n, n, H) messages, zero outside the pairs, -> (G, n, H) per receiver."""
        if aggr == "max":
            return messages.amax(dim=2)
        total = messages.sum(dim=2)
        return total / degree if aggr == "mean" else total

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
        return (
            f"in_features={self.in_features}, hidden={self.hidden}, aggr={self.aggr!r}, "
            f"residual={self.residual}"
        )
