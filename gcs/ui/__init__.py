"""The operator's view in the browser: a live page of a flight, the same page over a tlog, and report.html.

:mod:`gcs.ui.snapshot` is what the control loop publishes (never blocking a
tick), :mod:`gcs.ui.server` serves the page and its WebSocket (FastAPI and
uvicorn, in a thread of their own), :mod:`gcs.ui.replay` plays a tlog back
through the same page, and :mod:`gcs.ui.report_html` writes the self-contained
``report.html`` beside ``report.md``.  The page's JavaScript and CSS ship in
``gcs/ui/static``; nothing is fetched from the network.
"""
