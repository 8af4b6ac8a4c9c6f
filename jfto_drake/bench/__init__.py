"""The benchmark: Table I, the solver comparison, the multimodality study (``harness``), and the
plans made without the planner that check the benchmark tasks and the simulation
(``reference_plans``, ``selfplan``). The planner never imports this package."""
