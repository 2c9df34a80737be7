"""The category-learning session in a browser: a static jsPsych site and its study server.

- :mod:`toolkit.online.site`: ``embryo web`` writes the site, the set's images (byte for byte,
  checked in the browser against their sha256 before the first trial), the session's config
  and, for a site run without the server (standalone, or in JATOS), the schedule of each
  counterbalanced slot.
- :mod:`toolkit.online.sessions`: what the server does with a participant: claims the slot
  under the set's assignment lock (the PsychoPy task's), writes the sidecar and the data file
  in the PsychoPy session's format, appends each trial durably and resumes a session whose
  tab was closed or whose server was killed.
- :mod:`toolkit.online.server`: ``embryo serve``, an aiohttp application over those.

The page itself is ``static/task.js`` (a jsPsych 8 timeline with a trial plugin of its own
that times the image by ``requestAnimationFrame``); jsPsych comes from npm (``package.json``,
installed by ``scripts/setup.sh``) and is copied into each site when it is built.
"""
