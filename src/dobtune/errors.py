"""Exceptions a user can see. Each subclasses a built-in so callers can catch broadly."""


class DobtuneError(Exception):
    """Base class of every error dobtune raises on purpose."""


class InputError(DobtuneError, ValueError):
    """Bad user input: a file, a key, what was expected and what was found.

    Parameters
    ----------
    message : str
        What is wrong, in one line.
    source : str, optional
        The file (or ``--option``) the value came from.
    key : str, optional
        The key path inside the source.
    expected, found : str, optional
        What was expected and what was found.
    """

    def __init__(self, message=None, *, source=None, key=None, expected=None, found=None):
        self.source, self.key, self.expected, self.found = source, key, expected, found
        self.detail = message
        super().__init__(self._format())

    def _format(self):
        where = ": ".join(str(s) for s in (self.source, self.key) if s)
        parts = []
        if self.detail:
            parts.append(self.detail)
        if self.expected is not None:
            parts.append(f"expected {self.expected}")
        if self.found is not None:
            parts.append(f"found {self.found}")
        text = "; ".join(parts) if parts else "invalid value"
        return f"{where}: {text}" if where else text


class SimulationError(DobtuneError, RuntimeError):
    """The integrator failed (step size underflow, too many steps, non-finite values)."""


def did_you_mean(word, options):
    """`` (did you mean 'X'?)`` for the option closest to ``word`` (difflib, cutoff 0.6), else ``""``:
    the one suggestion every unknown name (controller, key, file key) gets."""
    import difflib

    m = difflib.get_close_matches(str(word), [str(o) for o in options if isinstance(o, str)], n=1, cutoff=0.6)
    return f" (did you mean '{m[0]}'?)" if m else ""
