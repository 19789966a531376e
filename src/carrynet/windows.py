"""The windows of a closed loop: the plant episode cut into windows of one trace sample
(``sim.trace_dt_s``), each run as network then plant (docs/model.md §4, "Closed loop").

:class:`Windows` is what both closed loops share, the plain one
(:class:`carrynet.cosim.loop.ClosedLoop`, the reference) and the compiled one
(:class:`carrynet.closedloop.CompiledClosedLoop`): where the open (or next) window lies and
when every window has run. NumPy and the integer clock only (no MuJoCo).
"""

from __future__ import annotations

from carrynet.net.mac.tdma import to_ns


class Windows:
    """Mixin of a closed loop over ``n_steps`` physics steps of ``dt_s`` in windows of
    ``stride`` steps; the loop tells :attr:`k0`, the first step of its open (or next) window.
    """

    n_steps: int
    stride: int
    dt: float
    #: first physics step of the open (or next) window
    k0: int

    @property
    def k1(self) -> int:
        """One past the last physics step of the open (or next) window."""
        return min(self.n_steps, self.k0 + self.stride)

    @property
    def done(self) -> bool:
        """True when every window has run."""
        return self.k0 >= self.n_steps

    @property
    def window_end_ns(self) -> int:
        """End of the open (or next) window (ns)."""
        return to_ns(self.k1 * self.dt)
