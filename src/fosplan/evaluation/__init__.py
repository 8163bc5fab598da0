"""The application layer's experiments and report: what is neither method nor testbed.

Everything here runs the method (perception, models, planning) against the virtual
cell or against real recordings, and reports what it measured:

* experiments: :mod:`~fosplan.evaluation.table5` (the paper's Table V),
  :mod:`~fosplan.evaluation.refinements` (retime vs SQP), :mod:`~fosplan.evaluation.fos`
  (Table IV and the FOS studies), :mod:`~fosplan.evaluation.amplitude` (Table II),
  :mod:`~fosplan.evaluation.realdata` (curvature and Model 1 on real runs),
  :mod:`~fosplan.evaluation.calibration` (the testbed fitted to real runs),
  :mod:`~fosplan.evaluation.testbed_check` (the virtual cell against the paper's cell),
  all drawing their random numbers through :mod:`~fosplan.evaluation.trials`;
* the report: :mod:`~fosplan.evaluation.report` (Tables II-VI beside the paper's) and
  :mod:`~fosplan.evaluation.figures` (every figure);
* :mod:`~fosplan.evaluation.demo`: the end-to-end demo.

The command line (:mod:`fosplan.cli`) sits on top of it.
"""
