"""The leaderboard's static site: what a reader opens first.

``write_site`` (``build``) writes, under one folder that opens from disk with no network:

* ``index.html``: what the task is, the summary leaderboard, the verdict on the paper's
  claims and a link to every page (``index``);
* ``leaderboard.html``, ``leaderboard_conditions.html``, ``leaderboard_cost.html`` (and the
  cost table as Markdown and LaTeX) (``leaderboard``);
* ``systems/<system>.html``: the system's dynamics card, condition tables, box plots by
  rank, a reconstruction against the truth, the error between observations, parameter
  estimates (``system``);
* ``methods/<method>.html``: the method's card and its results on every condition
  (``method``);
* ``figures/*.svg`` (``figures``, matplotlib), and ``site.css`` and ``site.js``, the one
  stylesheet and script every page loads (sortable tables, vanilla JS).

Design: everything is derived from the records and the files beside them (the site names
no method); pages are plain HTML that reads without scripts (the best value of a column is
bold when rendered, sorting is the only script); the layout is one column that never
scrolls sideways (tables scroll in their own box), so it reads at desktop and phone widths;
figures are static SVG drawn with matplotlib (a dependency of rendering), sharp at any width,
with no script library or CDN behind them.
"""
