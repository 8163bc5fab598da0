"""``fosplan serve``: a planning service a cell controller calls over HTTP.

It keeps the robot, the predictor and the shipped paths warm in its workers and answers
``POST /v1/plan`` in milliseconds when no refinement is needed (``docs/service.md``).
The web application needs the ``service`` extra (``pip install 'fosplan[service]'``):
:mod:`fosplan.service.app` imports FastAPI, the other modules do not.

* :mod:`~fosplan.service.settings`: address, token, workers, limits;
* :mod:`~fosplan.service.schemas`: request and response documents;
* :mod:`~fosplan.service.context`: what a worker keeps warm;
* :mod:`~fosplan.service.jobs`: the work of one request in a worker;
* :mod:`~fosplan.service.pool`: the quick and the refinement lane;
* :mod:`~fosplan.service.auth`, :mod:`~fosplan.service.limits`: token and body size;
* :mod:`~fosplan.service.app`: the routes.
"""

from fosplan.service.settings import ServiceSettings, is_loopback, token_from_env

__all__ = ["ServiceSettings", "is_loopback", "token_from_env"]
