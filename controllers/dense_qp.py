"""One dense QP solved by qpOASES (``casadi.conic``), called through a zero-copy buffer.

Calling a CasADi function with numpy arrays converts every input element by element
(about 50 ns each: 0.5 ms for the condensed MPC QP's 29 × 29 Hessian and 122 × 29 rows, six
times the 0.09 ms qpOASES itself takes, hot-started).  :class:`DenseQP` keeps numpy arrays that a
``casadi.FunctionBuffer`` reads and writes in place, so a solve costs qpOASES's time: the caller
fills :attr:`DenseQP.h`, :attr:`DenseQP.g`, :attr:`DenseQP.a` and the bounds, calls
:meth:`DenseQP.solve` and reads :attr:`DenseQP.x` and the multipliers.  Same solver, same
options, same hot starts (qpOASES starts every solve from the previous one's working set) and
the same numbers as the ordinary call.  CasADi is imported only when the QP is built.
"""

from __future__ import annotations

import contextlib
import io
import os
import sys
from collections.abc import Iterator
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["QPOASES_OPTIONS", "DenseQP"]

Array = NDArray[np.float64]

#: qpOASES options of :class:`DenseQP`.  Every hot start with new matrices refactorises from
#: scratch, so drift correction and iterative refinement (qpOASES's MPC preset turns both off)
#: only cost time here: 15 % of a QP on 679 recorded MPC QPs, the solutions bit-identical.
QPOASES_OPTIONS: dict[str, Any] = {
    "printLevel": "none",
    "error_on_fail": False,
    "enableDriftCorrection": 0,
    "numRefinementSteps": 0,
}


@contextlib.contextmanager
def _quiet_stdout() -> Iterator[None]:
    """Silence stdout (qpOASES prints its copyright banner when a QP is built).

    Both levels: CasADi hands its C++ output to Python's ``sys.stdout`` when run from Python,
    and file descriptor 1 catches anything printed below it.
    """
    sys.stdout.flush()
    with contextlib.redirect_stdout(io.StringIO()):
        try:
            saved = os.dup(1)
        except OSError:  # no real stdout (e.g. a captured stream): Python's level is enough
            yield
            return
        try:
            with open(os.devnull, "w") as null:
                os.dup2(null.fileno(), 1)
                yield
        finally:
            os.dup2(saved, 1)
            os.close(saved)


class DenseQP:
    """min ½xᵀHx + gᵀx subject to lba ≤ Ax ≤ uba, lbx ≤ x ≤ ubx (H, A dense), by qpOASES.

    Parameters
    ----------
    n_x : int
        Number of variables [-].
    n_a : int
        Number of rows of A [-].
    name : str
        Name of the CasADi function.

    Attributes
    ----------
    h, a : ndarray (n_x, n_x), (n_a, n_x)
        Hessian and row matrix, written in place (column-major views of the solver's input).
    h_diagonal : ndarray (n_x,)
        A view of the Hessian's diagonal.
    g, lba, uba, lbx, ubx, x0 : ndarray
        Gradient, row bounds, variable bounds, start; written in place.
    x, lam_a, lam_x : ndarray
        Solution and multipliers of the last :meth:`solve` (overwritten by the next one).
    """

    def __init__(self, n_x: int, n_a: int, name: str = "dense_qp") -> None:
        self.n_x, self.n_a, self.name = int(n_x), int(n_a), name
        self._build()

    def _build(self) -> None:
        """Build the solver and bind the input and output arrays to its buffer."""
        import casadi as ca

        n_x, n_a = self.n_x, self.n_a
        with _quiet_stdout():
            self._qp = ca.conic(
                self.name, "qpoases",
                {"h": ca.Sparsity.dense(n_x, n_x), "a": ca.Sparsity.dense(n_a, n_x)},
                dict(QPOASES_OPTIONS),
            )  # fmt: skip
            buffers: tuple[Any, Any] = self._qp.buffer()  # a new memory: the banner again
        self._buf, self._eval = buffers
        # every input's nonzeros (dense, column-major), zero for the unused ones
        self._inputs = [np.zeros(self._qp.sparsity_in(i).nnz()) for i in range(self._qp.n_in())]
        self._outputs = [np.zeros(self._qp.sparsity_out(i).nnz()) for i in range(self._qp.n_out())]
        for i, arr in enumerate(self._inputs):
            self._buf.set_arg(i, arr.data)
        for i, arr in enumerate(self._outputs):
            self._buf.set_res(i, arr.data)
        inp = dict(zip(self._qp.name_in(), self._inputs, strict=True))
        out = dict(zip(self._qp.name_out(), self._outputs, strict=True))
        # column-major storage seen as C-order (rows, cols) arrays: assignments land in place
        self.h = inp["h"].reshape(n_x, n_x).T
        self.h_diagonal = inp["h"][:: n_x + 1]  # a view: H's diagonal
        self.a = inp["a"].reshape(n_x, n_a).T
        self.g, self.lba, self.uba = inp["g"], inp["lba"], inp["uba"]
        self.lbx, self.ubx, self.x0 = inp["lbx"], inp["ubx"], inp["x0"]
        self.x, self.lam_a, self.lam_x = out["x"], out["lam_a"], out["lam_x"]

    def solve(self) -> tuple[bool, str]:
        """Solve with the current inputs.

        Returns
        -------
        success : bool
            qpOASES succeeded (CasADi's unified return status ``SOLVER_RET_SUCCESS``, which is
            ``stats()['success']``).
        status : str
            Its return status.
        """
        self._eval()
        if self._buf.ret() == 0:  # CasADi's unified return status SOLVER_RET_SUCCESS
            return True, "Successful return."
        stats = self._buf.stats()  # a dict built on demand: only for the failure's reason
        return bool(stats.get("success", False)), str(stats.get("return_status", "unknown"))

    def __getstate__(self) -> dict[str, Any]:
        """Only the sizes and the inputs: the buffer is rebuilt on unpickling."""
        return {
            "n_x": self.n_x, "n_a": self.n_a, "name": self.name,
            "inputs": [arr.copy() for arr in self._inputs],
        }  # fmt: skip

    def __setstate__(self, state: dict[str, Any]) -> None:
        """Rebuild the solver and its buffer, restore the inputs."""
        self.n_x, self.n_a, self.name = state["n_x"], state["n_a"], state["name"]
        self._build()
        for arr, saved in zip(self._inputs, state["inputs"], strict=True):
            arr[:] = saved
