"""The leaderboard's static site: what a reader opens first.

``write_site`` (``build``) writes, under one folder that opens from disk with no network:

* ``index.html``: above the fold, the headline (what the benchmark asks, the best method
  without the truth, where the paper's method ranks and ties, the graded tally of the
  paper's claims: ``front``); then what the task is, its caveats and the tables' marks, the
  summary leaderboard, the critical-difference diagram of the mean ranks (``ranks``), the
  verdict, the downloads (``trials.csv`` and the rest), the run's provenance and how to cite
  it (``about``), and a link to every page (``index``);
* ``leaderboard.html``, ``leaderboard_conditions.html``, ``leaderboard_cost.html`` (and the
  cost table as Markdown and LaTeX) (``leaderboard``);
* ``dynamics/<system>.html``: the system's dynamics card as a page (``system``);
* ``systems/<system>.html``: the system's dynamics card, condition tables, box plots by
  rank, a reconstruction against the truth, the error between observations, parameter
  estimates (``system``);
* ``methods/<method>.html``: the method's card and its results on every condition
  (``method``);
* ``figures/*.svg`` (``figures``, matplotlib), and ``site.css`` and ``site.js``, the one
  stylesheet and script every page loads (sortable tables and filters, vanilla JS; a bar
  on top of every page links the main pages and the index's list of every page).

Design: everything is derived from the records and the files beside them (the site names
no method but the paper's, which is marked on every table and drawn in its own colour);
pages are plain HTML that reads without scripts (the best value of a column is bold when
rendered; sorting and filtering are the only scripts); the layout is one column that never
scrolls sideways (tables scroll in their own box, their header row and first column pinned),
so it reads at desktop and phone widths, light or dark;
figures are static SVG drawn with matplotlib (a dependency of rendering), sharp at any width,
with no script library or CDN behind them.
"""
