"""The ``fosplan`` command line.

Only this package configures logging handlers and prints; the library logs.

- :mod:`fosplan.cli.root`: the application, its root options (``--version``,
  ``--verbose``, ``--debug``), the order of its commands and :func:`main`, the
  console script.
- :mod:`fosplan.cli.common`: the exit codes (0 ok, 1 infeasible, 2 invalid input, 3
  internal error; ``docs/cli.md``), the one error mapping
  (:func:`~fosplan.cli.common.reports_errors` for the commands,
  :func:`~fosplan.cli.common.run_cli` behind :func:`main` for usage and internal errors)
  and the option types and checks the commands share.
- :mod:`fosplan.cli.cell`: the robot and the virtual cell (``robot``, ``pickup``,
  ``plan``, ``execute``).
- :mod:`fosplan.cli.realdata`: real MoCap recordings and point clouds
  (``curvature``, ``model1``, ``amplitude``, ``calibrate``).
- :mod:`fosplan.cli.campaign`: simulation and training (``simulate``, ``train``);
  the training workflow is :func:`fosplan.cli.training.train_model`.
- :mod:`fosplan.cli.reporting`: tables and reports (``evaluate``, ``demo``,
  ``testbed-check``).
"""

from __future__ import annotations

from fosplan.cli.root import app, main

__all__ = ["app", "main"]
