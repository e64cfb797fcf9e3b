"""Rendering results: the leaderboard, the paper's tables and the reproduction report, as
Markdown (tabulate), LaTeX (booktabs) and HTML (a static page from a jinja2 template)."""
