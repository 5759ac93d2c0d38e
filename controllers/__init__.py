"""lcegait.controllers — feedforward, feedback and optimal heating for the LCE plant.

Nothing is implemented here yet; see the project's open issues (PI, cycle-to-cycle and CasADi
duty-cycle design build on :mod:`plant`).
"""

__all__: list[str] = []
