"""Simulation: run a built closed-loop diagram with Drake's ``Simulator``, turn its logs into a
:class:`~vsdrake.sim.record.SimulationRecord` (``.npz``), compute the metrics of a run (with
the arm's joint metrics), and the plain numpy loop of the same method (the speed baseline)."""
