"""The plant without the wire, now :class:`gcs.embedded.DirectTransport`; kept for the tests that import it here."""

from gcs.embedded import DirectTransport

__all__ = ["DirectTransport"]
