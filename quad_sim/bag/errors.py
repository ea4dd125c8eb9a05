"""The one exception of quad_sim.bag."""


class BagError(Exception):
    """A bag cannot be written or read; the message is one line naming the cause."""
