"""A transformer over the set of objects, attention biased by the pairwise relative geometry."""

from __future__ import annotations

import math

import torch
from torch import Tensor, nn

from pantry.keys import N_CLASSES
from pantry.model.dense import dense_layout, flat_output


class PairAttention(nn.Module):
    r"""One pre-norm transformer encoder layer over the objects of each scene whose attention
    sees what each pair of boxes is to each other.

    Self-attention alone compares :math:`\mathbf{q}_i` with :math:`\mathbf{k}_j`, dot products
    of per-object embeddings, which is a poor way to say "j's goal box overlaps i's box". So
    the pair's relative geometry :math:`\mathbf{r}_{ij}` (as in :class:`Relational`) goes
    through a small MLP into a bias per head on the attention logits and an offset on the
    value that j sends to i:

    .. math::
        [\mathbf{b}_{ij}, \mathbf{e}_{ij}] &= \Phi(\mathbf{r}_{ij}) \\
        a_{ij} &= \mathrm{softmax}_j\!\left(\mathbf{q}_i^\top \mathbf{k}_j / \sqrt{d}
            + b_{ij}\right) \\
        \mathbf{h}_i &\leftarrow \mathbf{h}_i + \mathbf{W}_o \textstyle\sum_j a_{ij}
            (\mathbf{v}_j + \mathbf{e}_{ij}) \\
        \mathbf{h}_i &\leftarrow \mathbf{h}_i + \mathrm{FFN}(\mathrm{LN}(\mathbf{h}_i))

    (per head, :math:`\mathbf{q}, \mathbf{k}, \mathbf{v}` from :math:`\mathrm{LN}(\mathbf{h})`).
    Every object attends to itself too, so a scene of one object is well defined.
    """

    def __init__(self, hidden: int, heads: int, pair_features: int) -> None:
        super().__init__()
        if hidden % heads:
            raise ValueError(f"hidden ({hidden}) must be a multiple of heads ({heads})")
        self.heads = heads
        self.norm_attn = nn.LayerNorm(hidden)
        self.qkv = nn.Linear(hidden, 3 * hidden)
        self.out = nn.Linear(hidden, hidden)
        self.pair = nn.Sequential(
            nn.Linear(pair_features, hidden), nn.ReLU(), nn.Linear(hidden, heads + hidden)
        )
        self.norm_ffn = nn.LayerNorm(hidden)
        self.ffn = nn.Sequential(nn.Linear(hidden, 2 * hidden), nn.ReLU(), nn.Linear(2 * hidden, hidden))

    def forward(self, h: Tensor, r: Tensor, allowed: Tensor) -> Tensor:
        """h (G, n, H) node states, r (G, n, n, P) pair geometry, allowed (G or 1, n, n): j -> i."""
        g, n, width = h.shape
        d = width // self.heads
        q, k, v = self.qkv(self.norm_attn(h)).split(width, dim=-1)  # (G, n, H) each
        q, k, v = (t.reshape(g, n, self.heads, d).transpose(1, 2) for t in (q, k, v))  # (G, heads, n, d)
        pair = self.pair(r)  # (G, n, n, heads + H)
        bias = pair[..., : self.heads].permute(0, 3, 1, 2)  # (G, heads, n, n)
        offset = pair[..., self.heads :].reshape(g, n, n, self.heads, d)  # (G, n, n, heads, d)
        logits = q @ k.transpose(-1, -2) / math.sqrt(d) + bias  # (G, heads, n, n), [g, :, i, j]
        logits = logits.masked_fill(~allowed.unsqueeze(1), float("-inf"))
        weights = logits.softmax(dim=-1)  # (G, heads, n, n)
        attended = weights @ v  # (G, heads, n, d): sum_j a_ij v_j
        attended = attended + torch.einsum("ghij,gijhd->ghid", weights, offset)  # + sum_j a_ij e_ij
        h = h + self.out(attended.transpose(1, 2).reshape(g, n, width))
        return h + self.ffn(self.norm_ffn(h))


class Attention(nn.Module):
    r"""Per-object action logits from a stack of :class:`PairAttention` layers.

    Objects are a set: there is no positional encoding of the object index, so permuting
    the objects permutes the logits. As in :class:`Relational`, no absolute :math:`x, y`
    reaches the network, so shifting a whole scene on the table changes nothing: a token
    starts from :math:`[\mathbf{g}_i - \mathbf{p}_i, p^z_i, g^z_i (, \mathbf{s}_i)]` through a
    Linear, and the pairs see

    .. math::
        \mathbf{r}_{ij} = \left[\mathbf{p}_j - \mathbf{p}_i,\; \mathbf{g}_j - \mathbf{p}_i,\;
            \mathbf{p}_j - \mathbf{g}_i,\; \mathbf{g}_j - \mathbf{g}_i\;
            (,\; \mathbf{s}_i,\; \mathbf{s}_j)\right],

    then a LayerNorm and a Linear give the class logits. Batched over graphs of mixed sizes
    by padding to the largest and masking the padding out of the attention.

    Args:
        in_features (int, optional): 6 (pos, goal) or 9 (with sizes). (default: :obj:`6`)
        hidden (int, optional): Token width. (default: :obj:`64`)
        layers (int, optional): Encoder layers. (default: :obj:`3`)
        heads (int, optional): Attention heads; must divide ``hidden``. (default: :obj:`4`)
        n_classes (int, optional): Output logits per node. (default: :obj:`3`)
    """

    def __init__(
        self,
        in_features: int = 6,
        hidden: int = 64,
        layers: int = 3,  # two hops (blocked-by chains) and a round to read them out
        heads: int = 4,
        n_classes: int = N_CLASSES,
    ) -> None:
        super().__init__()
        if in_features not in (6, 9):
            raise ValueError(f"in_features must be 6 (pos, goal) or 9 (pos, goal, size), got {in_features!r}")
        if layers < 1:
            raise ValueError(f"layers must be >= 1, got {layers!r}")
        self.in_features = in_features
        self.include_sizes = in_features == 9
        n_sizes = 3 if self.include_sizes else 0
        self.embed = nn.Linear(5 + n_sizes, hidden)
        self.layers = nn.ModuleList(PairAttention(hidden, heads, 12 + 2 * n_sizes) for _ in range(layers))
        self.norm = nn.LayerNorm(hidden)
        self.head = nn.Linear(hidden, n_classes)

    def forward(self, x: Tensor, batch: Tensor, n_graphs: int) -> Tensor:
        """Logits (N, n_classes) for node features x (N, F) of n_graphs complete graphs."""
        if x.shape[1] != self.in_features:
            raise ValueError(f"expected {self.in_features} node features, got x of shape {tuple(x.shape)}")
        dense, valid, rank = dense_layout(x, batch, n_graphs)  # (G, n, F)
        n = dense.shape[1]
        if valid is None:  # one size: everything attends to everything
            allowed = torch.ones(1, n, n, dtype=torch.bool, device=x.device)
        else:  # padding neither sends nor, harmlessly, receives (its rows attend to themselves)
            allowed = (valid.unsqueeze(2) & valid.unsqueeze(1)) | torch.eye(
                n, dtype=torch.bool, device=x.device
            )
        return flat_output(self.forward_dense(dense, allowed), batch, rank)  # (N, C)

    def forward_dense(self, x: Tensor, allowed: Tensor) -> Tensor:
        """Logits (G, n, C) for graphs laid out as (G, n, F)."""
        pos, goal = x[..., 0:3], x[..., 3:6]  # (G, n, 3)
        sizes = x[..., 6:9] if self.include_sizes else x[..., 6:6]  # (G, n, 3) or (G, n, 0)
        n = x.shape[1]
        h = self.embed(torch.cat([goal - pos, pos[..., 2:3], goal[..., 2:3], sizes], dim=-1))  # (G, n, H)
        pi, pj = pos.unsqueeze(2), pos.unsqueeze(1)  # (G, n, 1, 3) receiver, (G, 1, n, 3) sender
        gi, gj = goal.unsqueeze(2), goal.unsqueeze(1)
        si = sizes.unsqueeze(2).expand(-1, -1, n, -1)  # (G, n, n, S)
        sj = sizes.unsqueeze(1).expand(-1, n, -1, -1)
        r = torch.cat([pj - pi, gj - pi, pj - gi, gj - gi, si, sj], dim=-1)  # (G, n, n, 12 + 2S)
        for layer in self.layers:
            h = layer(h, r, allowed)
        return self.head(self.norm(h))  # (G, n, C)
