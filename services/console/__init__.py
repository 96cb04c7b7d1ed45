"""The live web console at ``/``: the page and its assets (``static/``, shipped as package data), its router
(``routes.py``) and the WebSocket fan-out of the live mill's telemetry (``hub.py``)."""
