"""The link's errors: each carries one line a user can act on."""


class LinkError(RuntimeError):
    """A connection cannot be opened, or a vehicle does not answer or refuses."""
