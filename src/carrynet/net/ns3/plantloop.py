"""The closed loop over ns-3, fast: the co-simulation's windows of one trace sample (as
``carrynet.cosim``'s plain closed loop runs them) with the same outcome, but with the network
advanced once per *block* of windows and each robot's newest command kept incrementally.

- A block is one window when the sampling policy reads the plant (it sees the plant at every
  window's start) or a leadership policy decides during the run (the log's leaders of the
  undecided frames are those of the window's end); else it runs from one position update to
  the next (``network.ns3.mobility_dt_s``): in between nothing the network does depends on
  the plant, so the network runs the whole block, the commands of its windows follow, and the
  plant steps the block at once (the plant's result does not depend on how its steps are cut,
  tested in ``tests/test_cosim.py``).
- The commands: :class:`Availability` holds, per robot, the packets it can use that it has not
  used yet (its own at generation, the others' delivered to it at arrival); each window applies
  those available by each physics step to a running newest generation time per robot
  (:func:`window_commands`; a block's windows in one call, :func:`block_commands`), the
  arithmetic of ``carrynet.cosim.robot_commands``, including that a window only looks at the
  packets generated from ``t0 - d_max`` on.

The plant is duck-typed (the network layer does not import it): ``run`` has ``stride``,
``step(u (k, N, 2))``; ``view_at(k0, age0_s)`` returns the plant's view at step ``k0``.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from carrynet.mission import DIRECTIONS
from carrynet.net.command import epoch_nb, set_command_nb
from carrynet.net.lazyjit import njit
from carrynet.net.mac.tdma import to_ns


class Availability:
    """Pending ``(available_s, robot, generated_s, packet)`` of every packet a robot can use
    but has not used yet; capacity ``size`` entries."""

    def __init__(self, size: int, n_robots: int) -> None:
        self.t_s = np.empty(size)
        self.robot = np.empty(size, dtype=np.int64)
        self.gen_s = np.empty(size)
        self.packet = np.empty(size, dtype=np.int64)
        self.count = 0
        self.newest_s = np.full(n_robots, -np.inf)  # newest generation used so far per robot

    def add(self, t_s: Any, robot: Any, gen_s: Any, packet: Any) -> None:
        """Append entries (scalars or equal-length arrays)."""
        t_s = np.atleast_1d(t_s)
        c, k = self.count, t_s.size
        self.reserve(k)
        self.t_s[c : c + k], self.robot[c : c + k] = t_s, robot
        self.gen_s[c : c + k], self.packet[c : c + k] = gen_s, packet
        self.count = c + k

    def add_one(self, t_s: float, robot: int, gen_s: float, packet: int) -> None:
        """Append one entry (what :meth:`add` does with scalars, without its arrays)."""
        c = self.count
        self.reserve(1)
        self.t_s[c], self.robot[c], self.gen_s[c], self.packet[c] = t_s, robot, gen_s, packet
        self.count = c + 1

    def reserve(self, k: int) -> None:
        """Room for ``k`` more entries: grow when there is not (never in practice)."""
        if self.count + k > self.t_s.size:
            for name in ("t_s", "robot", "gen_s", "packet"):
                old = getattr(self, name)
                setattr(self, name, np.concatenate((old, np.empty(max(k, old.size), old.dtype))))


@njit(cache=True)
def window_commands(t_s, first, t_av, robot, gen, packet, count, newest, leaders, t_rot_s,
                    segment_s, n_segments, directions, u, age):  # fmt: skip
    """One window's commands (``u (T, N, 2)``, ``age (T, N)`` filled in place) at the sorted
    times ``t_s (T,)``: entries of packets before ``first`` are dropped, each other entry
    applies from the first time at or after it is available (``newest (N,)`` updated), and
    the ones not yet available are kept. Returns the number of entries kept (compacted to the
    front). The same values as ``carrynet.cosim.robot_commands`` on the window's tail of the
    log with the newest generations before it."""
    n_epochs = leaders.shape[0]
    for k in range(t_s.shape[0]):
        t = t_s[k]
        for e in range(count):
            if packet[e] >= first and t_av[e] <= t and gen[e] > newest[robot[e]]:
                newest[robot[e]] = gen[e]
        lead = leaders[epoch_nb(t, t_rot_s, n_epochs)]
        for i in range(newest.shape[0]):
            age[k, i] = set_command_nb(u, k, i, t, lead, newest[i], segment_s, n_segments,
                                       directions)  # fmt: skip
    last, kept = t_s[-1], 0
    for e in range(count):
        if packet[e] >= first and t_av[e] > last:
            t_av[kept], robot[kept], gen[kept], packet[kept] = t_av[e], robot[e], gen[e], packet[e]
            kept += 1
    return kept


@njit(cache=True)
def block_commands(k0, k1, stride, dt_s, cuts_ns, gen_ns, n_gen, first, t_av, robot, gen,
                   packet, count, newest, leaders, t_rot_s, segment_s, n_segments, directions,
                   u, age):  # fmt: skip
    """The windows of steps ``k0..k1`` (``stride`` steps each) in one call: window ``w``'s
    first packet is the first generated (``gen_ns[:n_gen]``, sorted) at or after
    ``cuts_ns[w]``, its times ``arange(w0, w1) * dt_s``, its commands
    :func:`window_commands` (``u``, ``age`` of the block, ``(k1 - k0, N, ...)``). Returns
    ``(first, count)`` after the last window."""
    for w, w0 in enumerate(range(k0, k1, stride)):
        w1 = min(k1, w0 + stride)
        while first < n_gen and gen_ns[first] < cuts_ns[w]:
            first += 1
        a, b = w0 - k0, w1 - k0
        count = window_commands(np.arange(w0, w1) * dt_s, first, t_av, robot, gen, packet,
                                count, newest, leaders, t_rot_s, segment_s, n_segments,
                                directions, u[a:b], age[a:b])  # fmt: skip
    return first, count


def blocks_by_window(loop: Any) -> bool:
    """True when the closed loop must run window by window (a block of one window)."""
    return bool(loop.ep.reads_plant or loop.triggers or loop.lead_state is not None)


def run_with_plant(
    loop: Any, run: Any, n_steps: int, dt_s: float, view_at: Callable[[int, np.ndarray], Any]
) -> tuple[Any, np.ndarray]:
    """Run the episode of the :class:`~carrynet.net.ns3.loop.Ns3Loop` ``loop`` with the plant
    run ``run`` (``n_steps`` of ``dt_s``): the packet log and the command ages ``(n_steps,
    N)`` s of every step. The outcome of the plain windows of ``carrynet.cosim`` (tested)."""
    cfg = loop.ep.cfg
    nr, stride = cfg.n_robots, run.stride
    ages = np.zeros((n_steps, nr))
    d_max_ns = to_ns(cfg.channel.d_max_s)
    by_window = blocks_by_window(loop)
    consts = (cfg.mission.segment_s, cfg.mission.n_segments, DIRECTIONS)
    av, first, k0 = loop.available, 0, 0
    while k0 < n_steps:
        k1 = min(n_steps, k0 + stride)
        if not by_window:  # on to the window whose start sets the positions next
            s0 = loop.sync_ns  # the positions set at k0 (advance below) or before
            last = s0 if loop.move_due(s0) else loop.last_move_ns
            while k1 < n_steps and loop.window_sync_ns(k1 * dt_s) - last < loop.mob_dt_ns:
                k1 = min(n_steps, k1 + stride)
        age0 = ages[k0 - 1] + dt_s if k0 else np.full(nr, np.inf)
        loop.advance(to_ns(k1 * dt_s), view_at(k0, age0))
        u = np.zeros((k1 - k0, nr, 2))
        cuts = np.array([to_ns(w0 * dt_s) - d_max_ns - 1 for w0 in range(k0, k1, stride)])
        first, av.count = block_commands(
            k0, k1, stride, dt_s, cuts, loop.gen_ns, loop.j, first, av.t_s, av.robot,
            av.gen_s, av.packet, av.count, av.newest_s, loop.leaders_so_far(),
            loop.ep.epoch_s, *consts, u, ages[k0:k1],
        )  # fmt: skip
        run.step(u)
        k0 = k1
    return loop.finish(view_at(n_steps, ages[-1] + dt_s)), ages
