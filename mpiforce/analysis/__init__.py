"""Analysis layer: estimates, diagnostics, the response and figures.

Dependency rule: may use ``chains`` results and numpy; reads files only
through ``store``.  Never runs a sampler.
"""

from .diagnostics import EnsembleSummary, exact_summary, summarize_chains
from .response import broadening, lattice_line_response, response

__all__ = ["EnsembleSummary", "broadening", "exact_summary", "lattice_line_response", "response", "summarize_chains"]
