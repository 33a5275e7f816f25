"""The domain exception of every dicycle package."""


class ParameterError(ValueError):
    """A parameter is missing, of the wrong type, not finite or out of its range (the message
    names it and its unit)."""
