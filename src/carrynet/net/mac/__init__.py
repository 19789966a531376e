"""Medium access control: the :class:`~carrynet.net.mac.base.Mac` interface, its registry
and the built-in TDMA and CSMA MACs (registered when :mod:`carrynet.net` is imported)."""

from carrynet.net.mac.base import Mac, MacBase, register_mac

__all__ = ["Mac", "MacBase", "register_mac"]
