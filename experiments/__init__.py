"""lcegait.experiments — runnable studies and the ``lcegait`` command line."""

__all__: list[str] = []
