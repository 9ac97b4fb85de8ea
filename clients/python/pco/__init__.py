"""pco: a Python client of the phononic crystal optimizer's coordinator (API.md).

::

    import pco
    c = pco.Client("http://127.0.0.1:7070", token=None)
    job = c.submit("examples/quick.toml"); c.wait(job["id"])
    df = c.evaluations_frame(job["id"])
"""

__version__ = "0.1.0"

from . import _errors  # noqa: E402
from ._errors import *  # noqa: E402,F401,F403  (the error classes, listed in _errors.__all__)
from ._client import TERMINAL, Client, Event, extract_tar, load_job, parse_sse  # noqa: E402

__all__ = [
    "Client",
    "Event",
    "parse_sse",
    "load_job",
    "extract_tar",
    "TERMINAL",
    "__version__",
    *_errors.__all__,
]
