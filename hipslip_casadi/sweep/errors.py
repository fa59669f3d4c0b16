"""The sweep's own exception."""

from __future__ import annotations

from ..exceptions import HipSlipError


class SweepError(HipSlipError, RuntimeError):
    """A sweep could not run to the end (a worker died, the cluster is unusable, an unexpected error)."""
