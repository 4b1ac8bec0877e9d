"""The protocol package's error types.

Everything in :mod:`protocol` that rejects input raises a subclass of
:class:`ProtocolError` (itself a :class:`ValueError`), with a message that says
what was wrong and what is accepted.
"""


class ProtocolError(ValueError):
    """Invalid input to the protocol core: a bad FAP, a malformed frame or file."""


class UnknownFAPError(ProtocolError, KeyError):
    """A FAP number or name that MPEG-4 does not define."""

    def __str__(self) -> str:  # KeyError would repr() the message
        return str(self.args[0]) if self.args else ""


class FAPUError(ProtocolError):
    """A neutral face from which the FAP units cannot be measured."""
