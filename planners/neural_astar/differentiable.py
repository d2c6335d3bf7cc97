"""Neural A*'s differentiable search, batched (torch): what training back-propagates through.

The search is that of ``planners.neural_astar.search`` (same heuristic, same offers, same
selection order, the goal ends it) run for a whole batch at once on flat ``(N, H*W)`` tensors.
Each step selects one node per problem by a straight-through argmax: the forward value is the
one-hot of the open node with the least ``f`` (ties to the lowest cell index), the gradient is
that of ``softmax(-f / sqrt(W))`` over the open list, i.e. of ``exp(-f / sqrt(W))`` normalised
over the open nodes as in the paper. As in the original implementation, the loop runs until
every problem of the batch is solved (or the limit), and a solved problem goes on selecting its
goal, which stays open: its history no longer changes, but those selections still add gradient
(``planners.neural_astar.search.post_solve_steps``). ``g`` carries no gradient: gradients reach
the guidance cost ``phi`` through ``h`` (hence ``f``) and through the selections. The search history
(selected nodes, as a map) is what the loss compares with the optimal path.

Opening neighbours needs no convolution: only the selected node's 8 neighbours can change, so
they are gathered from a fixed neighbour table, which keeps each step to a few small tensor
operations besides the full-map ``f``, the softmax and the history update.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch

from planners.neural_astar.search import TIE_BREAK

_OFFSETS = ((-1, -1), (-1, 0), (-1, 1), (0, -1), (0, 1), (1, -1), (1, 0), (1, 1))


def neighbour_table(height: int, width: int, device: torch.device | str = "cpu") -> torch.Tensor:
    """(H*W, 8) long: the flat index of each cell's 8 neighbours, -1 off the map."""
    rows = torch.arange(height).repeat_interleave(width)
    cols = torch.arange(width).repeat(height)
    out = []
    for dr, dc in _OFFSETS:
        r, c = rows + dr, cols + dc
        inside = (r >= 0) & (r < height) & (c >= 0) & (c < width)
        out.append(torch.where(inside, r * width + c, torch.full_like(r, -1)))
    return torch.stack(out, dim=1).to(device)


def heuristic_maps(
    goals: torch.Tensor, height: int, width: int, dtype: torch.dtype
) -> torch.Tensor:
    """(N, H*W): ``chebyshev + TIE_BREAK * euclidean`` to each problem's goal (flat index)."""
    rows = torch.arange(height, dtype=dtype).repeat_interleave(width)[None]
    cols = torch.arange(width, dtype=dtype).repeat(height)[None]
    gr = (goals // width).to(dtype)[:, None]
    gc = (goals % width).to(dtype)[:, None]
    dr = (rows - gr).abs()
    dc = (cols - gc).abs()
    cheb = (dr + dc) - torch.minimum(dr, dc)
    return cheb + TIE_BREAK * torch.sqrt(dr * dr + dc * dc)


@dataclass
class SearchOutput:
    """``histories`` (N, H*W): selected nodes (differentiable in training); ``expansions`` (N):
    how many were selected; ``solved`` (N) bool: the goal was selected within the limit;
    ``parents`` (N, H*W) long: each reached node's parent (the start its own)."""

    histories: torch.Tensor
    expansions: torch.Tensor
    solved: torch.Tensor
    parents: torch.Tensor


def differentiable_astar(
    phi: torch.Tensor,
    free: torch.Tensor,
    starts: torch.Tensor,
    goals: torch.Tensor,
    g_ratio: float = 0.5,
    limit: int | None = None,
) -> SearchOutput:
    """Run the search for a batch.

    ``phi`` (N, H, W): guidance costs (with gradient, or not); ``free`` (N, H, W): 1 = free;
    ``starts``, ``goals`` (N,) long: flat cell indices; ``limit``: most selections per problem
    (the paper's Tmax times H*W; default H*W). The selection is made from ``phi``'s dtype.
    """
    n, height, width = phi.shape
    cells = height * width
    device, dtype = phi.device, phi.dtype
    limit = cells if limit is None else int(limit)
    phi_flat = phi.reshape(n, cells)
    free_flat = free.reshape(n, cells).to(torch.bool)
    table = neighbour_table(height, width, device)
    rows = torch.arange(n, device=device)
    h = heuristic_maps(goals, height, width, dtype).to(device) + phi_flat
    phi_const = phi_flat.detach()
    g = torch.zeros(n, cells, dtype=dtype, device=device)
    open_ = torch.zeros(n, cells, dtype=torch.bool, device=device)
    closed = torch.zeros(n, cells, dtype=torch.bool, device=device)
    open_[rows, starts] = True
    parents = torch.full((n, cells), -1, dtype=torch.long, device=device)
    parents[rows, starts] = starts
    histories = torch.zeros(n, cells, dtype=dtype, device=device)
    expansions = torch.zeros(n, dtype=torch.long, device=device)
    solved = torch.zeros(n, dtype=torch.bool, device=device)
    temperature = math.sqrt(width)
    inf = torch.tensor(float("inf"), dtype=dtype, device=device)
    grad = torch.is_grad_enabled() and phi.requires_grad
    for _ in range(limit):
        f = g_ratio * g + (1.0 - g_ratio) * h
        key = torch.where(open_, f.detach(), inf)
        chosen = key.argmin(dim=1)
        has_open = open_.any(dim=1)
        hard = torch.zeros(n, cells, dtype=dtype, device=device)
        hard[rows, chosen] = 1.0
        if grad:
            # A copy: autograd keeps the mask, and open_ changes in place below.
            logits = torch.where(open_.clone(), -f / temperature, -inf)
            soft = torch.softmax(logits, dim=1)
            soft = torch.where(has_open[:, None], soft, torch.zeros_like(soft))
            step = hard + (soft - soft.detach())
        else:
            step = hard
        step = step * has_open[:, None].to(dtype)
        # As in the original implementation, a solved problem keeps selecting its goal (which
        # stays open) until the whole batch is solved: its history is unchanged (clamped at 1),
        # but its selections still carry gradient.
        histories = torch.clamp(histories + step, 0.0, 1.0)
        unsolved = ~solved & has_open
        expansions = expansions + unsolved.long()
        solved = solved | (unsolved & (chosen == goals))
        still = unsolved & ~solved
        # Close the selected nodes (a goal stays open) and offer their neighbours g(u) + phi(u).
        closed[rows[has_open], chosen[has_open]] = True
        open_[rows[still], chosen[still]] = False
        nb = table[chosen]  # (N, 8)
        inside = nb >= 0
        nbc = nb.clamp(min=0)
        offer = (g[rows, chosen] + phi_const[rows, chosen])[:, None]
        g_nb = g.gather(1, nbc)
        open_nb = open_.gather(1, nbc)
        closed_nb = closed.gather(1, nbc)
        free_nb = free_flat.gather(1, nbc)
        take = inside & free_nb & ~closed_nb & (~open_nb | (g_nb > offer)) & has_open[:, None]
        rr = rows[:, None].expand_as(nb)[take]
        vv = nb[take]
        g[rr, vv] = offer.expand_as(g_nb)[take]
        open_[rr, vv] = True
        parents[rr, vv] = chosen[:, None].expand_as(nb)[take]
        if bool(solved.all()):
            break
    return SearchOutput(histories, expansions, solved, parents)


def backtrack(parents: torch.Tensor, start: int, goal: int, width: int) -> list[tuple[int, int]]:
    """The path start..goal of one problem from its ``parents`` row (flat indices)."""
    row = parents.tolist()
    cells = [goal]
    while cells[-1] != start:
        cells.append(int(row[cells[-1]]))
    cells.reverse()
    return [divmod(c, width) for c in cells]
