"""``autosweep studio``: check and correct a photo's model in the browser.

One process: a local web server (:mod:`.server`, aiohttp) over one editing session
(:mod:`.session`), the modeling code called in-process with the networks loaded once.

* :mod:`.session` -- the versions of the model (undo, redo), Save and reopen;
* :mod:`.corrections` -- the corrections as operations on the masks, a profile's body,
  the size and the numbers (the edit library's own operations);
* :mod:`.actions` -- the page's requests, checked, applied to the session;
* :mod:`.view` -- what the page shows of a version (parts, masks, the tinted masks);
* :mod:`.server` -- the web server and what it lets in (host, token, body size, files);
* ``static/`` -- the page (HTML, JS, CSS) and three.js, vendored (``static/vendor/three``).

Only :mod:`.server` imports the web framework, so the session is usable without it.
"""
