"""The plant without the wire, now :class:`gcs.flight.embedded.DirectTransport`; kept for the tests that import it here."""

from gcs.flight.embedded import DirectTransport

__all__ = ["DirectTransport"]
