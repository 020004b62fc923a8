"""Central finite differences for the tangent tests (a helper module, not a test file)."""
from __future__ import annotations

import numpy as np


def fd_jacobian(fun, x0, h):
    """d fun / d x0 by central differences of step h: fun maps an array shaped like x0 to
    any array; the result is (fun size, x0 size)."""
    x0 = np.asarray(x0, float)
    cols = []
    for k in range(x0.size):
        d = np.zeros(x0.size)
        d[k] = h
        cols.append((np.ravel(fun((x0.ravel() + d).reshape(x0.shape))) - np.ravel(fun((x0.ravel() - d).reshape(x0.shape))))
                    / (2 * h))
    return np.array(cols).T
