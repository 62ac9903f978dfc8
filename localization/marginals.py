"""Marginal covariances of a solved factor graph, when Cholesky cannot take it.

`gtsam.Marginals` factorizes by Cholesky, which squares the condition number. A parked
rover's 2 mm odometry steps next to a position known only to metres (keyframes with no
fix within `gnss_association_s`, as in bags recorded while the parked odometry ran out
of phase with the fixes) made it throw IndeterminantLinearSystem after Levenberg-
Marquardt had solved the graph. Such a graph goes through iSAM2 with QR instead,
linearized at the same solution: the Python bindings do not expose Marginals' own QR
option.
"""

from __future__ import annotations

from typing import Protocol

import gtsam
import numpy as np
from numpy.typing import NDArray


class MarginalCovariances(Protocol):
    def marginalCovariance(self, key: int) -> NDArray[np.float64]: ...


def marginals_at(graph: gtsam.NonlinearFactorGraph, solution: gtsam.Values) -> MarginalCovariances:
    """Marginals of `graph` linearized at `solution`: by Cholesky, else by QR."""
    try:
        return gtsam.Marginals(graph, solution)
    except RuntimeError as e:
        if "Indeterminate linear system" not in str(e):
            raise
    params = gtsam.ISAM2Params()
    params.setFactorization("QR")
    isam = gtsam.ISAM2(params)
    isam.update(graph, solution)
    return isam
