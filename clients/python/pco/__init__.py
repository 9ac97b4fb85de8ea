"""pco: a Python client of the phononic crystal optimizer's coordinator (API.md).

::

    import os, pco
    c = pco.Client("http://127.0.0.1:7070", token=os.environ.get("PCO_TOKEN"))
    job = c.submit("examples/quick.toml"); c.wait(job["id"])
    df = c.evaluations_frame(job["id"])
    mu, omega, energy = c.spectrum(job)          # numpy arrays
    answer = pco.evaluate("http://127.0.0.1:7171", [1.6, 0.4] * 4)  # one worker, directly
"""

__version__ = "0.1.0"

from . import _errors  # noqa: E402
from ._errors import *  # noqa: E402,F401,F403  (the error classes, listed in _errors.__all__)
from ._client import (  # noqa: E402
    STRIPE_COLUMNS,
    TERMINAL,
    Client,
    Event,
    Spectrum,
    evaluate,
    extract_tar,
    load_job,
    parse_sse,
    stripes,
)

__all__ = [
    "Client",
    "Event",
    "Spectrum",
    "evaluate",
    "stripes",
    "STRIPE_COLUMNS",
    "parse_sse",
    "load_job",
    "extract_tar",
    "TERMINAL",
    "__version__",
    *_errors.__all__,
]
