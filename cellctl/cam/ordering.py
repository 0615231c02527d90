"""Travel ordering: nearest neighbour, then 2-opt with free start points, under precedence (mm).

Each item offers candidate entry points. A closed contour is left where it was
entered; an open chain has two candidates (its ends) and is left at the other end.
``before[i]`` is the item that must come after item ``i`` (its container: holes
before their outer, islands before the hole around them), or -1.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree


@dataclass
class Item:
    cands: np.ndarray        # (k, 2) candidate entry points, mm
    closed: bool = True      # closed: exit = entry; open: k == 2 and exit = the other end
    after: int = -1          # index of the item this one must precede (-1: none)


@dataclass
class Tour:
    order: list[int]         # item indices in cutting order
    choice: list[int]        # chosen candidate per item (indexed by item)
    travel: float            # mm from the start point through every entry/exit


def _exit(items: list[Item], i: int, c: int) -> np.ndarray:
    it = items[i]
    return it.cands[c] if it.closed else it.cands[1 - c]


def travel_length(items: list[Item], order: list[int], choice: list[int], start: np.ndarray) -> float:
    """Total rapid length (mm) from ``start`` through the tour (no return)."""
    p = np.asarray(start, dtype=float)
    total = 0.0
    for i in order:
        q = items[i].cands[choice[i]]
        total += float(np.hypot(*(q - p)))
        p = _exit(items, i, choice[i])
    return total


def nearest_neighbour(items: list[Item], start: np.ndarray, fixed_start: bool = False) -> Tour:
    """Greedy tour: always the nearest allowed candidate (``fixed_start``: only candidate 0 of closed items)."""
    n = len(items)
    if n == 0:
        return Tour([], [], 0.0)
    owner_l, cand_l = [], []
    for i, it in enumerate(items):
        k = 1 if (fixed_start and it.closed) else len(it.cands)
        owner_l.append(np.full(k, i))
        cand_l.append(np.arange(k))
    owner = np.concatenate(owner_l)
    offs = np.concatenate([[0], np.cumsum([len(o) for o in owner_l])])
    cidx = np.concatenate(cand_l)
    pts = np.vstack([it.cands[:k] for it, k in zip(items, [len(o) for o in owner_l])])
    pending = np.zeros(n, dtype=np.int64)  # children not yet cut
    for it in items:
        if it.after >= 0:
            pending[it.after] += 1
    done = np.zeros(n, dtype=bool)
    alive = np.ones(len(pts), dtype=bool)
    tree, tree_idx = cKDTree(pts), np.arange(len(pts))
    n_alive = len(pts)
    order, choice = [], [0] * n
    p = np.asarray(start, dtype=float)
    total = 0.0
    while len(order) < n:
        found = -1
        k = 8
        while found < 0:
            kk = min(k, len(tree_idx))
            _, nn = tree.query(p, k=kk)
            nn = np.atleast_1d(nn)
            cand = tree_idx[nn[nn < len(tree_idx)]]
            free = alive[cand] & (pending[owner[cand]] == 0)  # the nearest free one, in distance order
            if free.any():
                found = int(cand[int(np.argmax(free))])
            if found < 0:
                if kk >= len(tree_idx):
                    ok = np.nonzero(alive & (pending[owner] == 0))[0]
                    found = int(ok[np.argmin(np.hypot(*(pts[ok] - p).T))])
                k *= 4
        i = int(owner[found])
        c = int(cidx[found])
        order.append(i)
        choice[i] = c
        done[i] = True
        alive[offs[i]:offs[i + 1]] = False
        n_alive -= int(offs[i + 1] - offs[i])
        if items[i].after >= 0:
            pending[items[i].after] -= 1
        total += float(np.hypot(*(pts[found] - p)))
        p = _exit(items, i, c)
        if len(order) < n and n_alive < 0.5 * len(tree_idx):
            tree_idx = np.nonzero(alive)[0]
            tree = cKDTree(pts[tree_idx])
    return Tour(order, choice, total)


def _reselect(items: list[Item], order: list[int], choice: list[int], start: np.ndarray) -> None:
    """Choose each closed item's entry to minimise distance from the previous exit to the next entry."""
    prev = np.asarray(start, dtype=float)
    for k, i in enumerate(order):
        it = items[i]
        if it.closed and len(it.cands) > 1:
            if k + 1 < len(order):
                j = order[k + 1]
                nxt = items[j].cands[choice[j]]
                cost = np.hypot(*(it.cands - prev).T) + np.hypot(*(it.cands - nxt).T)
            else:
                cost = np.hypot(*(it.cands - prev).T)
            choice[i] = int(np.argmin(cost))
        elif not it.closed:
            nxt = items[order[k + 1]].cands[choice[order[k + 1]]] if k + 1 < len(order) else None
            costs = []
            for c in (0, 1):
                d = float(np.hypot(*(it.cands[c] - prev)))
                if nxt is not None:
                    d += float(np.hypot(*(it.cands[1 - c] - nxt)))
                costs.append(d)
            choice[i] = int(np.argmin(costs))
        prev = _exit(items, i, choice[i])


def two_opt(items: list[Item], tour: Tour, start: np.ndarray, budget_s: float = 2.0, window: int = 400,
            neighbours: int = 10) -> Tour:
    """Improve a tour by segment reversals (neighbour lists) and re-chosen start points, keeping precedence."""
    order = list(tour.order)
    choice = list(tour.choice)
    n = len(order)
    start = np.asarray(start, dtype=float)
    if n < 3:
        _reselect(items, order, choice, start)
        return Tour(order, choice, travel_length(items, order, choice, start))
    after = np.array([it.after for it in items])
    deadline = time.monotonic() + budget_s
    for _round in range(6):
        _reselect(items, order, choice, start)
        improved_round = False
        entry = np.array([items[i].cands[choice[i]] for i in order])
        exitp = np.array([_exit(items, i, choice[i]) for i in order])
        kn = min(neighbours + 1, n)
        tree = cKDTree(entry)
        _, near = tree.query(exitp, k=kn)
        order_arr = np.array(order)
        near_items = order_arr[np.atleast_2d(near)]           # items whose entry is near each exit
        near_of = {int(order_arr[k]): near_items[k].tolist() for k in range(n)}
        _, start_near = tree.query(start, k=kn)
        start_near = order_arr[np.atleast_1d(start_near)].tolist()
        pos = np.zeros(len(items), dtype=np.int64)
        pos[order_arr] = np.arange(n)
        improved = True
        while improved and time.monotonic() < deadline:
            improved = False
            for a in range(-1, n - 1):
                # edge (a -> a+1): exit of position a (or the start) to entry of position a+1
                pa = start if a < 0 else exitp[a]
                cands = start_near if a < 0 else near_of[order[a]]
                i = a + 1
                for m in cands:
                    j = int(pos[m])
                    if j <= i or j - i > window:
                        continue
                    new_first = _entry_reversed(items, order[j], choice)
                    new_last = _exit_reversed(items, order[i], choice)
                    nxt = entry[j + 1] if j + 1 < n else None
                    old = float(np.hypot(*(entry[i] - pa)))
                    new = float(np.hypot(*(new_first - pa)))
                    if nxt is not None:
                        old += float(np.hypot(*(nxt - exitp[j])))
                        new += float(np.hypot(*(nxt - new_last)))
                    if new < old - 1e-9:
                        seg_items = order[i:j + 1]
                        inseg = set(seg_items)
                        if any(after[t] in inseg for t in seg_items):
                            continue
                        for t in seg_items:
                            if not items[t].closed:
                                choice[t] = 1 - choice[t]
                        order[i:j + 1] = seg_items[::-1]
                        pos[np.array(order[i:j + 1])] = np.arange(i, j + 1)
                        entry[i:j + 1] = np.array([items[t].cands[choice[t]] for t in order[i:j + 1]])
                        exitp[i:j + 1] = np.array([_exit(items, t, choice[t]) for t in order[i:j + 1]])
                        improved = improved_round = True
                        break
                if time.monotonic() > deadline:
                    break
        if not improved_round or time.monotonic() > deadline:
            break
    _reselect(items, order, choice, start)
    return Tour(order, choice, travel_length(items, order, choice, start))


def _entry_reversed(items: list[Item], i: int, choice: list[int]) -> np.ndarray:
    it = items[i]
    return it.cands[choice[i]] if it.closed else it.cands[1 - choice[i]]


def _exit_reversed(items: list[Item], i: int, choice: list[int]) -> np.ndarray:
    return items[i].cands[choice[i]]  # reversed, an open item leaves where it used to enter


def plan_tour(items: list[Item], start: tuple[float, float] = (0.0, 0.0), budget_s: float = 2.0) -> Tour:
    """Nearest neighbour with free start points, improved by 2-opt; precedence kept throughout."""
    s = np.asarray(start, dtype=float)
    return two_opt(items, nearest_neighbour(items, s), s, budget_s=budget_s)


def check_precedence(items: list[Item], order: list[int]) -> bool:
    """True when every item comes before the one it must precede."""
    pos = {i: k for k, i in enumerate(order)}
    return all(it.after < 0 or pos[i] < pos[it.after] for i, it in enumerate(items))


__all__ = ["Item", "Tour", "nearest_neighbour", "two_opt", "plan_tour", "travel_length", "check_precedence"]
