"""The live tuner in the browser (``underwalk tune``): a Starlette app with one WebSocket.

:mod:`underwalk.web.protocol` parses the page's messages, builds the changed
scenario through the scenario loader's validation and turns runs into what the
page draws; :mod:`underwalk.web.server` serves the page (``static/``, shipped in
the package: no CDN) and runs the simulations off the event loop. Starlette and
uvicorn come with the optional extra ``tune`` (``pip install "underwalk[tune]"``).
See docs/tuner.md.
"""

__all__ = ["protocol", "server"]
